"""Builder ``cartpole-hw``: the 2,570 real cart-pole runs of SensorsINI ``Recordings V1``.

Same processing as every recording (`dynfm.data.builders.recordings`), with what this rig
needs fixed here rather than left to a config:

- state ``[position, positionD, angle, angleD]`` (m, m/s, rad, rad/s), angle 0 = upright;
  **velocities are the logged ones** (``positionD``, ``angleD``), not re-estimated;
- the logged angle wraps at ±π: it is unwrapped inside each window (the window starts in
  [-π, π));
- action ``Q``, the normalized motor command in [-1, 1] (not a force in N);
- the log is at a nominal 50 Hz with occasional dropped samples: windows only where every step
  is within ±50 % of the run's median step; ``dt`` of a window is its mean step;
- the upstream Train/Validate/Test folders are the train/val/test splits (by file).
"""

from __future__ import annotations

from typing import Any

from dynfm.data.builders import register_builder
from dynfm.data.builders.recordings import RecordingsBuilder
from dynfm.data.registry import deep_merge
from dynfm.data.trajectory import DataError

DEFAULT_GENERATOR: dict[str, Any] = {
    "time": "time",
    "states": ["position", "positionD", "angle", "angleD"],
    "actions": ["Q"],
    "unwrap": ["angle"],
    "stride": 32,
    "gap_tolerance": 0.5,
    "params": {"rig": "SensorsINI cart-pole (Recordings V1)", "action": "Q, normalized motor command in [-1, 1]",
               "velocities": "logged"},
}


def _resolved(cfg: dict[str, Any]) -> dict[str, Any]:
    out = dict(cfg)
    out["generator"] = deep_merge(DEFAULT_GENERATOR, cfg.get("generator") or {})
    sp = out.get("splits") or {}
    if sp.get("by", "folder") != "folder":
        raise DataError("config splits.by: cartpole-hw keeps the upstream Train/Validate/Test split ('folder')")
    out["splits"] = {"by": "folder", "folders": {"train": "Train", "val": "Validate", "test": "Test"}, **sp}
    return out


@register_builder("cartpole-hw")
class CartPoleHWBuilder(RecordingsBuilder):
    """Windows of the SensorsINI recordings, split by the upstream folders."""

    def resolve(self, cfg: dict[str, Any]) -> dict[str, Any]:
        return _resolved(cfg)
