"""What a fit ran, on the board and in ``leaderboard validate``: from the records' ``fit`` field, and
"not recorded" where a record has none (the first recipe's, and models that report no ``fit_info``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from dynfm.harness import load_results
from dynfm.harness.protocol_files import load_protocol
from dynfm.harness.results_file import ResultsFile
from dynfm.harness.runner import run_benchmark
from dynfm.leaderboard import tables
from dynfm.leaderboard.cli import build_leaderboard
from dynfm.leaderboard.validate import check_record, validate_folder
from test_harness_toys import Good, toy_loader, toy_sha, write_protocol

REPO = Path(__file__).resolve().parents[1]


class Stepped(Good):
    """`Good` that reports a fit of 4 optimizer steps, stopped by its schedule (what `fit_info` says)."""

    def fit_info(self) -> dict:
        return {"steps_planned": 4, "steps": 4, "stopped_by": "schedule"}


def test_fit_text_summarizes_the_repeats_and_says_what_is_missing() -> None:
    a = {"steps_planned": 630, "steps": 52, "stopped_by": "max_seconds"}
    b = {"steps_planned": 630, "steps": 58, "stopped_by": "max_seconds"}
    assert tables.fit_text([a, b]) == "52–58 of 630 steps, max_seconds"
    done = {**a, "stopped_by": "schedule", "steps": 630}
    assert tables.fit_text([a, done]) == "52–630 of 630 steps, max_seconds / schedule"
    assert tables.fit_text([None, float("nan")]) == "not recorded"  # NaN: the frame's cell of a missing field
    assert tables.fit_text([a, None]) == "52 of 630 steps, max_seconds; not recorded in 1 of 2 runs"
    assert tables.fit_text([{"ridge": 0.0, "examples": 10}]) == "recorded, no optimizer steps"


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    root = tmp_path_factory.mktemp("fit")
    bench = root / "benchmark"
    bench.mkdir()
    proto = load_protocol(write_protocol(bench, budgets="{'*': {}}", repeats=2))
    results = root / "results"
    toys = str(Path(__file__).with_name("test_harness_toys.py"))
    run_benchmark(f"{toys}:Good", proto, results_dir=results, name="lr", progress=False, loader=toy_loader)
    run_benchmark(f"{__file__}:Stepped", proto, results_dir=results, name="fnn", progress=False, loader=toy_loader)
    run_benchmark(f"{toys}:ZeroShot", proto, results_dir=results, name="fm-pre", progress=False, loader=toy_loader)
    mp = pytest.MonkeyPatch()
    mp.setenv("DYNFM_BENCHMARK", str(bench))
    yield build_leaderboard(results, root / "board", make_plots=False, current_sha=toy_sha), results
    mp.undo()


def test_the_board_gives_each_entry_what_its_fits_ran(board) -> None:  # noqa: ANN001
    res, results = board
    assert all("fit" not in r for r in ResultsFile(results / "lr" / "results.jsonl").read())
    assert all(r["fit"]["steps"] == 4 for r in ResultsFile(results / "fnn" / "results.jsonl").read())
    fit = {(e.model, e.dataset, e.fraction): e.fit for e in res.entries}
    assert fit[("lr", "toy-a@v1", 0.25)] == "not recorded"
    assert fit[("fnn", "toy-a@v1", 0.25)] == "4 of 4 steps, schedule"
    assert fit[("fm-pre", "toy-a@v1", 0.0)] == "no fit"
    readme = (res.out / "README.md").read_text()
    assert f"| {' | '.join(tables.DETAIL_HEADER)} |" in readme
    rows = [ln for ln in readme.splitlines() if ln.startswith("| lr | from-scratch | 25 % |")]
    assert rows and all(ln.endswith("| not recorded |") for ln in rows), rows
    reports = {r.folder.name: r for r in res.valid}
    assert str(reports["lr"]).endswith("protocol toy (fit details not recorded in 8 runs))")
    assert "not recorded" not in str(reports["fnn"]) and "not recorded" not in str(reports["fm-pre"])


def test_a_fit_field_that_is_no_object_is_refused_by_name(board) -> None:  # noqa: ANN001
    _, results = board
    rec = ResultsFile(results / "fnn" / "results.jsonl").read()[0]
    assert check_record(rec, 1, "x.jsonl", "fnn") == []
    assert check_record({**rec, "fit": 400}, 1, "x.jsonl", "fnn") == [
        "x.jsonl: line 1: field 'fit' has type int, expected an object"
    ]


def test_the_committed_first_recipe_records_say_not_recorded() -> None:
    """Committed records are never rewritten: the board says "not recorded" where they carry no ``fit``."""
    folder = REPO / "leaderboard" / "results" / "fm-ft-r1"
    recs = [r for r in ResultsFile(folder / "results.jsonl").read() if r["protocol"] == "quick"]
    assert recs and not any("fit" in r for r in recs)
    rep = validate_folder(folder)
    assert rep.ok and rep.fit_not_recorded("quick") == len(recs)
    df = load_results(folder)
    entries = tables.aggregate(df[df["protocol"] == "quick"], {"fm-ft-r1": ("fine-tuned", False)})
    assert entries and {e.fit for e in entries} == {"not recorded"}
    steps = REPO / "leaderboard" / "results" / "fm-ft"
    df = load_results(steps)
    got = {e.fit for e in tables.aggregate(df[df["protocol"] == "quick-steps"], {"fm-ft": ("fine-tuned", False)})}
    recs = [r for r in ResultsFile(steps / "results.jsonl").read() if r["protocol"] == "quick-steps"]
    planned = {r["fit"]["steps_planned"] for r in recs}
    assert len(planned) == 1 and got and all(t.endswith(f"of {planned.pop():g} steps, schedule") for t in got), got
