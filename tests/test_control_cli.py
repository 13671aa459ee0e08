"""``dynfm control``: registered like the other groups, --help everywhere, run → report on the smoke protocol."""

from __future__ import annotations

from pathlib import Path

import pytest

from dynfm.cli import main


@pytest.mark.parametrize("cmd", [["control"], ["control", "run"], ["control", "report"], ["control", "validate"]])
def test_every_command_has_help(cmd: list[str], capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*cmd, "--help"])
    assert exc.value.code == 0 and "usage: dynfm control" in capsys.readouterr().out


def test_run_help_names_the_protocols_and_references(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["control", "run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "control-smoke" in out and "lqr" in out and "oracle" in out


def test_run_then_report(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    res = tmp_path / "res"
    assert main(["control", "run", "--model", "lqr", "--protocol", "control-smoke", "--results-dir", str(res),
                 "--quiet"]) == 0
    assert "| LQR | reference | 100% (5/5)" in capsys.readouterr().out
    assert main(["control", "report", "--results-dir", str(res), "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "control.md").exists() and (tmp_path / "out" / "trajectories.png").exists()
    assert main(["control", "validate", str(res)]) == 0


def test_bad_protocol_is_one_line_naming_the_field(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ndataset: cartpole-random-pink@v1\ntask: {name: balance}\nmpc: {horizon: 64}\n")
    assert main(["control", "run", "--model", "lqr", "--protocol", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "field 'mpc.horizon'" in err and err.count("\n") == 1
