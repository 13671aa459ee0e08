"""What the harness hands out per dataset kind.

* the oracle gets the simulator columns of an RKHS corpus (its function arrays) and is exact;
* results never carry a window of a real recording: they are committed and published, the
  recordings are not.
"""

from __future__ import annotations

import json
from pathlib import Path

from dynfm.cli import main

PROTOCOL = """
name: {name}
description: harness per-dataset behaviour
c: 32
m: 32
fractions: [1.0]
repeats: 1
zero_shot_repeats: 1
seed: 0
batch_size: 64
example_window: 0
timeouts: {{fit_s: 60, predict_s: 60}}
datasets:
{datasets}
budgets:
  "*": {{}}
"""


def run(tmp_path: Path, model: str, datasets: list[str]) -> dict[str, dict]:
    proto = tmp_path / "protocol.yaml"
    lines = "\n".join(f"  - {{id: {d}, preset: small, max_test_windows: 150}}" for d in datasets)
    proto.write_text(PROTOCOL.format(name="harness-columns", datasets=lines))
    rc = main(["bench", "run", "--model", model, "--protocol", str(proto), "--results-dir", str(tmp_path),
               "--no-progress"])
    assert rc == 0
    rows = (tmp_path / model / "results.jsonl").read_text().splitlines()
    return {json.loads(r)["dataset"]: json.loads(r) for r in rows}


def test_oracle_is_exact_on_rkhs_control(tmp_path: Path) -> None:
    rec = run(tmp_path, "oracle", ["rkhs-control@v1"])["rkhs-control@v1"]
    assert rec["status"] == "ok", rec.get("error")
    assert rec["mse"] < 1e-8  # float32 rounding only: the true simulator of every window
    base = run(tmp_path, "persistence", ["rkhs-control@v1"])["rkhs-control@v1"]
    assert base["mse"] > 1e-3  # on the same windows a real predictor is far from it


def test_example_window_only_for_generated_data(tmp_path: Path, mirror_dir: Path) -> None:
    recs = run(tmp_path, "persistence", ["cartpole-fixed-zero@v1", "furuta-qube-hw@v1"])
    assert recs["cartpole-fixed-zero@v1"]["status"] == "ok" and "example" in recs["cartpole-fixed-zero@v1"]
    assert recs["furuta-qube-hw@v1"]["status"] == "ok" and "example" not in recs["furuta-qube-hw@v1"]
