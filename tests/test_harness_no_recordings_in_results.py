"""Results never carry a window of a real recording: they are committed and published, the data is not."""

from __future__ import annotations

import json
from pathlib import Path

from dynfm.cli import main

PROTOCOL = """
name: example-windows
description: which results carry an example window
c: 32
m: 32
fractions: [1.0]
repeats: 1
zero_shot_repeats: 1
seed: 0
batch_size: 64
example_window: 0
timeouts: {fit_s: 60, predict_s: 60}
datasets:
  - {id: cartpole-fixed-zero@v1, preset: small, max_test_windows: 16}
  - {id: furuta-qube-hw@v1, preset: small, max_test_windows: 16}
budgets:
  "*": {}
"""


def test_example_window_only_for_generated_data(tmp_path: Path, mirror_dir: Path) -> None:
    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL)
    rc = main(["bench", "run", "--model", "persistence", "--protocol", str(proto), "--results-dir", str(tmp_path),
               "--no-progress"])
    assert rc == 0
    recs = {json.loads(line)["dataset"]: json.loads(line) for line in
            (tmp_path / "persistence" / "results.jsonl").read_text().splitlines()}
    assert recs["cartpole-fixed-zero@v1"]["status"] == "ok" and "example" in recs["cartpole-fixed-zero@v1"]
    assert recs["furuta-qube-hw@v1"]["status"] == "ok" and "example" not in recs["furuta-qube-hw@v1"]
