"""Builder ``cartpole-ip02``: 4 real swing-ups on a Quanser IP02 cart-pole (DFKI RIC).

A second, unseen rig: test only. State ``[cart_pos, cart_vel, pend_pos, pend_vel]`` with the
**logged** velocities, action ``force`` in N (saturating at ±6 N), 100 Hz; ``pend_pos`` starts
at π (hanging) and is kept continuous as logged (no wrapping). Windows of L = 64 with stride 16
(the runs are short: about 5 s each).

Splits: ``test`` holds all 4 runs. For few-shot tests there are two extra named splits over the
same runs, ``fewshot-train`` (one run, ``167332rtc.csv``: fine-tune on it) and
``fewshot-test`` (the other three). They are extra shards, so their windows carry their own
trajectory ids; ``source_file`` and ``start_index`` identify the same window in ``test``.
"""

from __future__ import annotations

from typing import Any

from dynfm.data.builders import register_builder
from dynfm.data.builders.recordings import RecordingsBuilder, file_entries
from dynfm.data.registry import deep_merge
from dynfm.data.trajectory import DataError

FEWSHOT_TRAIN = "167332rtc.csv"

DEFAULT_GENERATOR: dict[str, Any] = {
    "time": "time",
    "states": ["cart_pos", "cart_vel", "pend_pos", "pend_vel"],
    "actions": ["force"],
    "stride": 16,
    "params": {"rig": "Quanser IP02 cart-pole (DFKI RIC robust_codesign)", "action": "force, N",
               "velocities": "logged"},
}


def _resolved(cfg: dict[str, Any]) -> dict[str, Any]:
    out = dict(cfg)
    out["generator"] = deep_merge(DEFAULT_GENERATOR, cfg.get("generator") or {})
    runs = sorted(e["path"] for e in file_entries(out) if e["path"].endswith(".csv"))
    sp = dict(cfg.get("splits") or {})
    fs_train = sp.pop("fewshot_train", [FEWSHOT_TRAIN])
    if any(s in sp for s in ("train", "val")) or sp.get("by", "file") != "file":
        raise DataError("config splits: cartpole-ip02-hw is test-only (by: file, test: all)")
    unknown = [r for r in fs_train if r not in runs]
    if unknown:
        raise DataError(f"config splits.fewshot_train: unknown run(s) {unknown}; runs: {runs}")
    out["splits"] = {
        "by": "file",
        "test": runs,
        "extra": {"fewshot-train": list(fs_train), "fewshot-test": [r for r in runs if r not in fs_train]},
    }
    out["runs_per_shard"] = 1
    return out


@register_builder("cartpole-ip02")
class CartPoleIP02Builder(RecordingsBuilder):
    """Windows of the 4 IP02 swing-ups: a test split plus few-shot splits."""

    def resolve(self, cfg: dict[str, Any]) -> dict[str, Any]:
        return _resolved(cfg)
