"""The board's closed-loop section: real control records (control-smoke) rendered beside an open-loop folder."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from dynfm.control.protocol import load_control_protocol
from dynfm.control.track import CONTROL_FILE, run_control
from dynfm.leaderboard.cli import build_leaderboard

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("closed-loop") / "results"
    src = REPO / "leaderboard" / "results" / "persistence"
    (out / "persistence").mkdir(parents=True)
    shutil.copy2(src / "submission.yaml", out / "persistence" / "submission.yaml")
    smoke = [ln for ln in (src / "results.jsonl").read_text().splitlines() if json.loads(ln)["protocol"] == "smoke"]
    (out / "persistence" / "results.jsonl").write_text("\n".join(smoke) + "\n")  # one open-loop protocol: few plots
    proto = load_control_protocol("control-smoke")
    for spec in ("lqr", "persistence"):
        run_control(spec, proto, results_dir=out)
    return out


def test_the_board_shows_the_closed_loop_table_and_plots(results: Path, tmp_path: Path) -> None:
    res = build_leaderboard(results, tmp_path / "board", strict=True)
    assert not res.nothing_written, res.nothing_written
    page = (tmp_path / "board" / "README.md").read_text()
    section = page.split("## Closed loop: protocol `control-smoke`")[1]
    lqr = next(line for line in section.splitlines() if line.startswith("| LQR |"))
    assert "100% (5/5)" in lqr
    assert "| MPC(persistence) |" in section and "Spearman rank correlation" in section
    assert (tmp_path / "board" / "control" / "control-smoke" / "trajectories.png").stat().st_size > 1000
    assert "Closed loop: protocol control-smoke" in (tmp_path / "board" / "index.html").read_text()


def test_a_tampered_control_record_is_left_out_and_strict_writes_nothing(results: Path, tmp_path: Path) -> None:
    bad = tmp_path / "results"
    shutil.copytree(results, bad)
    path = bad / "lqr" / CONTROL_FILE
    rec = json.loads(path.read_text().splitlines()[0])
    rec["protocol_sha256"] = "0" * 64
    path.write_text(json.dumps(rec) + "\n")
    res = build_leaderboard(bad, tmp_path / "board", make_plots=False)
    page = (tmp_path / "board" / "README.md").read_text()
    assert "| LQR |" not in page and "Closed-loop records left out" in page and "lqr/control.jsonl" in page
    assert str(tmp_path) not in page  # no absolute path of the machine
    strict = build_leaderboard(bad, tmp_path / "strict", strict=True)
    assert strict.nothing_written and "closed-loop" in strict.nothing_written
    assert not (tmp_path / "strict").exists() and res.written
