"""The data of one run of the matrix: its `Cell`, what it loads (`RunData`), and a per-process cache.

Repeat ``r`` of fraction ``f`` trains on the manifest's subset ``(f, r)`` —
``load_dataset(spec, "train", fraction=f, repeat=r)`` — with seed ``protocol.seed + r``, so a
rerun anywhere sees the same ids and the same seed. ``fit`` gets that subset and the validation
split; ``predict`` gets only the test windows' context states, context actions and future
actions, never a test state after the context. A zero-shot model runs at fraction 0 and its
``fit`` gets empty sets (stats and card kept). A transfer entry (``train_on``) trains and
validates on one dataset and tests on another; the loaded sides are compared here
(`DataCache.check_transfer`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dynfm.data import api, registry
from dynfm.fileio import sha256_file
from dynfm.harness.protocol import DatasetEntry, Protocol, ProtocolError
from dynfm.harness.protocol_datasets import check_dt
from dynfm.harness.simulation import SimulationInput, record_from_windows
from dynfm.harness.val_holdout import split_holdout


@dataclass
class Cell:
    """One run of the matrix."""

    dataset: DatasetEntry
    fraction: float
    repeat: int
    seed: int

    @property
    def label(self) -> str:
        return f"{self.dataset.key} f={self.fraction:g} r={self.repeat}"


SIM_EXTRA = ("f_support", "f_alpha", "d_x")  # simulator columns besides params (RKHS corpora)


@dataclass
class RunData:
    """What one run needs: the training subset, validation, the test inputs and (parent only) truth."""

    train: Any
    val: Any
    x_ctx: np.ndarray
    u_ctx: np.ndarray
    u_future: np.ndarray
    x_future: np.ndarray
    params: list[str] | None
    meta: dict[str, Any]
    x_std: list[float]
    dataset_sha256: str | None
    # per-window columns a simulator needs besides ``params`` (the RKHS corpora's function arrays);
    # handed only to ``needs_params`` reference models, like ``params``
    sim_extra: dict[str, Any] | None = None
    # transfer entries: the manifest of the dataset trained on (``dataset_sha256`` is the test side)
    train_dataset_sha256: str | None = None
    # entries with ``simulation``: the initial window and the inputs of the whole test record (the
    # model's), and its measured states (the parent's only, like ``x_future``)
    simulation: SimulationInput | None = None
    simulation_truth: np.ndarray | None = None


def default_loader(spec: str, split: str, **kw: Any) -> Any:
    """``dynfm.data.api.load_dataset(spec, split=split, **kw)``: what runs load unless a caller replaces it."""
    return api.load_dataset(spec, split=split, **kw)


def manifest_sha256(ts: Any, d: DatasetEntry) -> str | None:
    """sha256 of the manifest.json the data came from (the loader puts it in the set's meta)."""
    sha = (getattr(ts, "meta", {}) or {}).get("manifest_sha256")
    if sha:
        return str(sha)
    return current_dataset_sha256(d.id, d.preset)


def current_dataset_sha256(spec: str, preset: str | None) -> str | None:
    """sha256 of the current manifest of a dataset; None if unknown.

    For a published version that is its ``datasets/<id>/vN/manifest.json`` (what every user's
    build must reproduce); for a preset, which is never published, the locally built manifest.
    """
    if not preset:
        try:
            path = registry.resolve(spec).published_manifest
            if path.exists():
                return sha256_file(path)
        except (FileNotFoundError, KeyError, ValueError):
            return None
    try:
        return str(api.open_manifest(spec, preset=preset, build=False, progress=False).sha256)
    except (FileNotFoundError, KeyError, ValueError):
        return None


class DataCache:
    """Per-process cache of test and validation splits (loaded once per dataset)."""

    def __init__(self, loader: Callable[..., Any] = default_loader, progress: bool = False) -> None:
        self.loader = loader
        self.progress = progress
        self._splits: dict[tuple, Any] = {}
        self._manifests: dict[str, Any] = {}
        self._records: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def _kw(self, d: DatasetEntry) -> dict[str, Any]:
        kw: dict[str, Any] = {"preset": d.preset} if d.preset else {}
        if self.loader is default_loader:
            kw["progress"] = self.progress
        return kw

    def split(self, d: DatasetEntry, split: str) -> Any:
        key = (d.key, split)
        if key not in self._splits:
            self._splits[key] = self.loader(d.id, split, **self._kw(d))
        return self._splits[key]

    def train_subset(self, d: DatasetEntry, fraction: float, repeat: int) -> Any:
        """Training subset ``(fraction, repeat)`` of the manifest.

        With the real data layer this is what ``load_dataset(spec, "train", fraction=, repeat=)``
        returns — the pool's rows with the manifest's ids for ``(fraction, repeat)`` — but the pool
        and the manifest are read once per dataset instead of once per run (resolving a recorded
        dataset's definition alone can take a second). A test checks the two agree.
        """
        d = d.train_source  # a transfer entry trains on another dataset
        if d.val_holdout is not None:  # the train split less its held-out validation windows
            ts = self.holdout(d)[0]
            ts.meta.update(fraction=1.0, repeat=int(repeat))
            return ts
        if d.train_split != "train":  # a custom train split (e.g. few-shot) is used whole
            ts = self.split(d, d.train_split).subset(list(range(len(self.split(d, d.train_split)))))
            ts.meta.update(split=d.train_split, fraction=1.0, repeat=int(repeat))
            return ts
        if self.loader is not default_loader:
            return self.loader(d.id, "train", fraction=fraction, repeat=repeat, **self._kw(d))
        if d.key not in self._manifests:
            self._manifests[d.key] = api.open_manifest(d.id, preset=d.preset, progress=self.progress)
        ids = self._manifests[d.key].fraction_ids(fraction, repeat)
        ts = self.split(d, "train").select_ids(ids)
        ts.meta.update(fraction=float(fraction), repeat=int(repeat))
        return ts

    def holdout(self, d: DatasetEntry) -> tuple[Any, Any]:
        """``(train, val)`` of an entry with ``val_holdout``: its train split cut in time (`split_holdout`)."""
        key = (d.key, d.train_split, "val_holdout")
        if key not in self._splits:
            where = f"{d.key} split {d.train_split}"
            self._splits[key] = split_holdout(self.split(d, d.train_split), float(d.val_holdout or 0.0), where)
        train, val = self._splits[key]
        return train.subset(list(range(len(train)))), val

    def validation(self, d: DatasetEntry) -> Any:
        """The validation set a fit gets: the entry's val split, or the held-out part of its train split."""
        return self.holdout(d)[1] if d.val_holdout is not None else self.split(d, d.val_split)

    def run_data(self, protocol: Protocol, cell: Cell, *, zero_shot: bool) -> RunData:
        d = cell.dataset
        test = self.split(d, d.test_split)
        if zero_shot or cell.fraction == 0:
            # empty sets that keep the stats and the card: a test-only dataset has no val split
            train = test.subset([])
            train.meta["split"] = "train"
            val_fit = test.subset([])
            val_fit.meta["split"] = "val"
        else:
            train = self.train_subset(d, cell.fraction, cell.repeat)
            val_fit = self.validation(d.train_source)
        train_sha = None
        if d.transfer:
            src = d.train_source
            train_sha = manifest_sha256(train, src) if len(train) else current_dataset_sha256(src.id, src.preset)
        x_ctx, u_ctx, u_fut, x_fut = test.windows(protocol.c, protocol.m)
        sim, sim_truth = None, None
        if d.simulation is not None:
            y_rec, u_rec = self.test_record(d)
            sim, sim_truth = SimulationInput(x0=y_rec[: protocol.c].copy(), u=u_rec), y_rec
        n = len(test) if d.max_test_windows is None else min(len(test), d.max_test_windows)
        stats = getattr(test, "stats", None) or {}
        x_std = stats.get("x_std") or np.asarray(test.x, dtype=np.float64).reshape(-1, test.d_x).std(0).tolist()
        return RunData(
            train=train,
            val=val_fit,
            x_ctx=np.ascontiguousarray(x_ctx[:n]),
            u_ctx=np.ascontiguousarray(u_ctx[:n]),
            u_future=np.ascontiguousarray(u_fut[:n]),
            x_future=np.ascontiguousarray(x_fut[:n]),
            params=list(test.params[:n]),
            sim_extra={k: v[:n] for k, v in (getattr(test, "extra", {}) or {}).items() if k in SIM_EXTRA} or None,
            meta=dict(getattr(test, "meta", {}) or {}),
            x_std=list(x_std),
            dataset_sha256=manifest_sha256(test, d),
            train_dataset_sha256=train_sha,
            simulation=sim,
            simulation_truth=sim_truth,
        )

    def test_record(self, d: DatasetEntry) -> tuple[np.ndarray, np.ndarray]:
        """The whole test record (states, inputs) reassembled from every test window (once per dataset)."""
        if d.key not in self._records:
            test = self.split(d, d.test_split)
            extra = getattr(test, "extra", {}) or {}
            if "start_index" not in extra or "source_file" not in extra:
                raise ProtocolError(
                    f"{d.key}: field 'simulation' needs test windows with 'start_index' and 'source_file' columns"
                )
            self._records[d.key] = record_from_windows(
                test.x, test.u, extra["start_index"], extra["source_file"], f"{d.key} split {d.test_split}"
            )
        return self._records[d.key]

    def check_transfer(self, protocol: Protocol, d: DatasetEntry) -> None:
        """The loaded sides of a transfer entry agree in d_x, d_u and (within tolerance) sample time.

        The definitions were compared by `check_datasets`; this catches what only the data says: a
        recorded rig's sample time is measured, not stated."""
        test = self.split(d, d.test_split)
        src = d.train_source
        train = self.split(src, src.train_split)
        i = protocol.datasets.index(d)
        for what, a, b in (("d_x", train.x.shape[-1], test.x.shape[-1]), ("d_u", train.u.shape[-1], test.u.shape[-1])):
            if a != b:
                raise ProtocolError(
                    f"{protocol.path}: field 'datasets[{i}].train_on': {src.key} has {what} = {a} but {d.key} has "
                    f"{what} = {b}; a transfer pair must share its state and action dimensions"
                )
        dt_a = float(np.median(np.asarray(train.dt, dtype=np.float64))) if len(train) else float("nan")
        dt_b = float(np.median(np.asarray(test.dt, dtype=np.float64))) if len(test) else float("nan")
        check_dt(protocol, d, dt_a, dt_b, f"median of the dt column of split {src.train_split} and {d.test_split}")
