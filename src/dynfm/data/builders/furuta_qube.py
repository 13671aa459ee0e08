"""Builder ``furuta-qube``: the 48 real Quanser QUBE-Servo 2 runs of Dahdah & Forbes (2023).

Processing (`dynfm.data.builders.recordings`) with this rig's choices:

- the first 500 samples (1 s) of each run are skipped, as the authors do;
- 500 Hz → 100 Hz: a zero-phase 4th-order Butterworth low-pass at 25 Hz (anti-alias, applied
  forwards and backwards, so -6 dB at 25 Hz and about -48 dB at the new Nyquist, 50 Hz), then
  every 5th sample; the action (``plant_input``, the applied voltage, saturated at ±10 V) is the
  mean over the 5 raw samples of each 10 ms interval;
- velocities are not logged: ``theta_dot`` and ``alpha_dot`` are the central difference of the
  low-passed encoder angles at 500 Hz (a filtered difference; raw differences of 2π/2048
  encoder steps would be quantized to 1.5 rad/s);
- state ``[theta_arm, alpha_pend, theta_arm_dot, alpha_pend_dot]`` (rad, rad/s), alpha 0 =
  upright; windows of L = 64 (0.64 s) with stride 32;
- runs are split by a seeded permutation of the 48 runs (5 val, 8 test), never by window.
"""

from __future__ import annotations

from typing import Any

from dynfm.data.builders import register_builder
from dynfm.data.builders.recordings import RecordingsBuilder
from dynfm.data.registry import deep_merge

# Quanser QUBE-Servo 2 courseware values (docs/paper.md, "Public facts used for the systems"),
# stored in every window's params.
QUBE_PARAMS: dict[str, Any] = {
    "Rm": 8.4, "kt": 0.042, "km": 0.042, "Mr": 0.095, "Lr": 0.085, "Mp": 0.024, "Lp": 0.129,
    "Jr": 0.095 * 0.085**2 / 12, "Jp": 0.024 * 0.129**2 / 12, "Dr": 0.0015, "Dp": 0.0005,
    "encoder_counts_per_rev": 2048, "voltage_limit": 10.0,
}

DEFAULT_GENERATOR: dict[str, Any] = {
    "time": "t",
    "states": ["theta", "alpha", "theta_dot", "alpha_dot"],
    "actions": ["plant_input"],
    "derive": {"theta_dot": {"from": "theta"}, "alpha_dot": {"from": "alpha"}},
    "skip_rows": 500,
    "resample": {"factor": 5},
    "filter": {"cutoff_hz": 25.0, "order": 4},
    "stride": 32,
    "params": {"rig": "Quanser QUBE-Servo 2 (Dahdah & Forbes 2023)", "action": "plant_input, V",
               "velocities": "filtered difference", "nominal": QUBE_PARAMS},
}


def _resolved(cfg: dict[str, Any]) -> dict[str, Any]:
    out = dict(cfg)
    out["generator"] = deep_merge(DEFAULT_GENERATOR, cfg.get("generator") or {})
    out["splits"] = {"by": "run", "val_runs": 5, "test_runs": 8, **(cfg.get("splits") or {})}
    return out


@register_builder("furuta-qube")
class FurutaQubeBuilder(RecordingsBuilder):
    """Windows of the QUBE-Servo recordings, split by run."""

    def resolve(self, cfg: dict[str, Any]) -> dict[str, Any]:
        return _resolved(cfg)
