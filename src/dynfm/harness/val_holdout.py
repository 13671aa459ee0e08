"""A validation set held out of the training split itself: the last part of each recorded run.

A few-shot protocol trains on one recorded run (``cartpole-ip02-hw``'s ``fewshot-train``) and has
no other run to validate on; validating on the training windows (``val: fewshot-train``) lets the
best step, ``fnn``'s early stopping and ``lr``'s ridge be chosen on windows the fit learned from.
A dataset entry's ``val_holdout: {last_fraction: F}`` instead splits every run of the training
split in time: the last ``ceil(F · n)`` of its ``n`` windows (ordered by ``start_index``) are the
validation set, and a training window is kept only if it ends before the first held-out window
starts (``start + L <= first held-out start``). Windows of a run overlap (``cartpole-ip02-hw``:
stride 16, L 64), so the windows that straddle the boundary are dropped from both sides: no
sample of a validation window is in any training window, and a validation window starts at
least ``L >= c + m`` steps after every training window's start.
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import numpy as np

from dynfm.harness.protocol import ProtocolError


def holdout_positions(ts: Any, last_fraction: float, where: str) -> tuple[list[int], list[int]]:
    """Row positions ``(train, val)`` of ``ts`` for ``val_holdout: {last_fraction}``, both in run and time order.

    ``ts`` needs the ``source_file`` and ``start_index`` columns (recorded datasets have them);
    ``where`` names the protocol entry in errors. A run too short to keep a training window and a
    validation window is an error naming it."""
    extra = getattr(ts, "extra", {}) or {}
    missing = [k for k in ("source_file", "start_index") if k not in extra]
    if missing:
        raise ProtocolError(
            f"{where}: field 'val_holdout' needs windows with 'source_file' and 'start_index' columns "
            f"(a recorded dataset's); this split has no {missing[0]!r}"
        )
    start = np.asarray(extra["start_index"], dtype=np.int64)
    runs: dict[str, list[int]] = defaultdict(list)
    for pos, src in enumerate(np.asarray(extra["source_file"]).tolist()):
        runs[str(src)].append(pos)
    length = int(ts.L)
    train: list[int] = []
    val: list[int] = []
    for src in sorted(runs):
        order = sorted(runs[src], key=lambda p: (int(start[p]), p))
        k = max(1, math.ceil(last_fraction * len(order)))
        held = order[len(order) - k :]
        first = int(start[held[0]])
        kept = [p for p in order[: len(order) - k] if int(start[p]) + length <= first]
        if not kept:
            raise ProtocolError(
                f"{where}: field 'val_holdout.last_fraction': run {src} has {len(order)} windows of {length} steps; "
                f"holding out the last {k} leaves no training window that ends before the first held-out one"
            )
        train += kept
        val += held
    return train, val


def split_holdout(ts: Any, last_fraction: float, where: str) -> tuple[Any, Any]:
    """``(train, val)`` subsets of ``ts`` (`TrajectorySet.subset`), each with its ``meta['split']`` saying
    which part of the split it is (``fewshot-train[train]``, ``fewshot-train[holdout]``)."""
    tr, va = holdout_positions(ts, last_fraction, where)
    name = str((getattr(ts, "meta", {}) or {}).get("split", "train"))
    train, val = ts.subset(tr), ts.subset(va)
    train.meta["split"] = f"{name}[train]"
    val.meta["split"] = f"{name}[holdout]"
    return train, val
