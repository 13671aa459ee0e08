"""The oracle reaches the physical limit on an RKHS corpus: the harness hands it the function columns."""

from __future__ import annotations

import json
from pathlib import Path

from dynfm.cli import main

PROTOCOL = """
name: oracle-rkhs
description: the oracle on an RKHS corpus
c: 32
m: 32
fractions: [1.0]
repeats: 1
zero_shot_repeats: 1
seed: 0
batch_size: 64
timeouts: {fit_s: 60, predict_s: 60}
datasets:
  - {id: rkhs-control@v1, preset: small, max_test_windows: 150}
budgets:
  "*": {}
"""


def test_oracle_is_exact_on_rkhs_control(tmp_path: Path) -> None:
    proto = tmp_path / "oracle-rkhs.yaml"
    proto.write_text(PROTOCOL)
    rc = main(["bench", "run", "--model", "oracle", "--protocol", str(proto), "--results-dir", str(tmp_path),
               "--no-progress"])
    assert rc == 0
    rec = json.loads((tmp_path / "oracle" / "results.jsonl").read_text().splitlines()[0])
    assert rec["status"] == "ok", rec.get("error")
    assert rec["mse"] < 1e-8  # float32 rounding only: the true simulator of every window
    # and persistence, on the same windows, is far from it (the test can fail)
    rc = main(["bench", "run", "--model", "persistence", "--protocol", str(proto), "--results-dir", str(tmp_path),
               "--no-progress"])
    base = json.loads((tmp_path / "persistence" / "results.jsonl").read_text().splitlines()[0])
    assert rc == 0 and base["mse"] > 1e-3
