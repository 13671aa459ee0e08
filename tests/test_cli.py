"""Every command of DESIGN.md's command line exists and answers --help."""

from __future__ import annotations

import pytest

from dynfm.cli import main

COMMANDS = [
    "datasets list", "datasets get", "datasets build", "datasets verify", "datasets info", "datasets export",
    "datasets import", "train pretrain", "train finetune", "bench run", "leaderboard validate",
    "leaderboard build", "plot mse-range", "plot trajectory", "plot vector-field",
]


@pytest.mark.parametrize("command", COMMANDS)
def test_command_has_help(command: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*command.split(), "--help"])
    assert exc.value.code == 0
    assert "usage: dynfm " + command in capsys.readouterr().out.replace("\n", " ")


def test_unknown_dataset_is_one_clear_line(capsys: pytest.CaptureFixture) -> None:
    assert main(["datasets", "info", "no-such-set"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dynfm: error: unknown dataset 'no-such-set'; known: ") and err.count("\n") == 1
