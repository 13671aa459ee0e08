"""Every command of the command line of docs/design.md exists and answers --help."""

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


def test_bench_help_lists_every_built_in_model_and_protocol(capsys: pytest.CaptureFixture) -> None:
    from pathlib import Path

    from dynfm.models.registry import BUILTINS

    protocols = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "benchmark").glob("*.yaml"))
    for cmd in (["bench", "run"], ["bench", "plan"]):
        with pytest.raises(SystemExit):
            main([*cmd, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        missing = [m for m in BUILTINS if f"{m} (" not in out] + [p for p in protocols if p not in out]
        assert not missing, f"`dynfm {' '.join(cmd)} --help` does not name {missing}"


def test_group_help_names_only_subcommands_that_exist(capsys: pytest.CaptureFixture) -> None:
    import re

    from dynfm.cli import build_parser

    parser = build_parser()
    groups = next(a for a in parser._actions if a.dest == "group")
    for name, gp in groups.choices.items():
        sub = next(a for a in gp._actions if a.dest == "command")
        listed = re.search(r"\(([a-z, -]+)\)$", gp.description).group(1).split(", ")
        assert listed == list(sub.choices), name
    with pytest.raises(SystemExit):
        main(["datasets", "--help"])
    first = capsys.readouterr().out.split("positional arguments")[0]  # the description line
    assert "fetch" not in first and "inspect" not in first and "import" in first


def test_list_options_take_spaces_or_commas(capsys: pytest.CaptureFixture) -> None:
    from dynfm.cli import build_parser

    parser = build_parser()
    run = ["bench", "run", "--model", "lr"]
    spaced = parser.parse_args([*run, "--datasets", "a@v1", "b@v1", "--fractions", "0.02", "1"])
    commas = parser.parse_args([*run, "--datasets", "a@v1,b@v1", "--fractions", "0.02,1"])
    assert spaced.datasets == commas.datasets == ["a@v1", "b@v1"]
    assert spaced.fractions == commas.fractions == [0.02, 1.0]
    assert parser.parse_args(["bench", "plan", "--model", "lr,fnn"]).model == ["lr", "fnn"]
    with pytest.raises(SystemExit):
        parser.parse_args([*run, "--fractions", "0.02,half"])
    assert "--fractions: 'half' is not a float" in capsys.readouterr().err
