"""The claims tables per baseline set: each ranks Ft against its own LR, FNN and ST only; X1 / X2
with each recipe's own models; F2 at 100 % named for what it is; zero-shot scores that stand in
across protocols, and the committed records that rule rests on."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

from dynfm.harness import load_results
from dynfm.harness.protocol import Protocol, parse_protocol
from dynfm.harness.protocol_files import load_protocol
from dynfm.harness.results_file import ResultsFile
from dynfm.harness.runner import run_benchmark
from dynfm.harness.submission import load_submission
from dynfm.leaderboard import claims, tables
from dynfm.leaderboard.cli import build_leaderboard
from dynfm.leaderboard.tables import Entry
from test_harness_toys import toy_loader, toy_sha, write_protocol

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "leaderboard" / "results"
FIX, PINK, HW = "cartpole-fixed-zero@v1", "cartpole-random-pink@v1", "cartpole-hw@v1"
LR_SET, PAPER_SET = claims.SECOND_RECIPE, claims.SECOND_RECIPE_VS_PAPER


def _e(protocol: str, model: str, ds: str, f: float, med: float, lo: float, hi: float, kind: str = "from-scratch",
       n: int = 3) -> Entry:
    return Entry(protocol=protocol, dataset=ds, model=model, kind=kind, fraction=f, n=n, n_na=0,
                 median=med, min=lo, max=hi)


def _claims(entries: list[Entry], roles: claims.Roles, protocol: str = "p",
            stand_ins: claims.StandIns | None = None) -> dict[str, claims.Claim]:
    return {c.id: c for c in claims.evaluate(entries, protocol, roles, stand_ins)}


# ----------------------------------------------------------------------------- a board of two baseline sets
MSE = {  # (dataset, fraction) -> median-ish score of each model; fnn beats fm-ft at toy-a 25 %, no paper baseline does
    "fm-ft": 1.0, "st": 3.0, "lr": 20.0, "fnn": 5.0, "lr-paper": 30.0, "fnn-paper": 6.0,
}


def _synthetic_folder(template: Path, results: Path, name: str, kind: str) -> None:
    """A results folder of ``name`` made from the records of ``template`` (a real run of the toy
    protocol): the same cells, with the scores of `MSE` (× 0.5 for fnn at toy-a 25 %, where it beats Ft)."""
    out = results / name
    out.mkdir(parents=True)
    sub = yaml.safe_load((template / "submission.yaml").read_text())
    sub.update(name=name, kind=kind, code=f"synthetic {name}")
    if kind == "fine-tuned":
        sub["pretraining_data"] = ["toy-corpus"]
    (out / "submission.yaml").write_text(yaml.safe_dump(sub))
    lines = []
    for rec in ResultsFile(template / "results.jsonl").read():
        s = MSE[name] * (1.0 + 0.1 * rec["repeat"])  # two repeats: a range of 10 % of the score
        if name == "fnn" and rec["dataset"] == "toy-a@v1" and rec["fraction"] == 0.25:
            s *= 0.1  # 0.5 and 0.55: below fm-ft's 1 and 1.1
        rec.update(model=name, mse=s, nmse=s, mse_per_step=[s] * rec["m"])
        lines.append(json.dumps(rec))
    (out / "results.jsonl").write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def two_sets(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    root = tmp_path_factory.mktemp("two-sets")
    bench = root / "benchmark"
    bench.mkdir()
    proto = load_protocol(write_protocol(bench, budgets="{'*': {}}", repeats=2))
    template = root / "template"
    run_benchmark("tests/test_harness_toys.py:Good", proto, results_dir=template, name="lr", kind="from-scratch",
                  progress=False, loader=toy_loader)
    results = root / "results"
    for name in MSE:
        _synthetic_folder(template / "lr", results, name, "fine-tuned" if name == "fm-ft" else "from-scratch")
    mp = pytest.MonkeyPatch()
    mp.setenv("DYNFM_BENCHMARK", str(bench))
    res = build_leaderboard(results, root / "board", make_plots=False, current_sha=toy_sha)
    yield res
    mp.undo()


def _table_rows(readme: str, title: str) -> dict[str, list[str]]:
    """The rows of the board's claims table headed ``title``, by claim id (cells as rendered)."""
    text = readme.split(f"### Claims of the paper, {title}\n", 1)[1].split("\n### ", 1)[0]
    rows = [ln.strip("|").split(" | ") for ln in text.splitlines() if re.match(r"\| [FX]\d", ln)]
    return {r[0].strip(): [c.strip() for c in r] for r in rows}


def test_each_baseline_set_gets_its_own_f1_verdict_on_the_board(two_sets) -> None:  # noqa: ANN001
    res = two_sets
    assert len(res.valid) == len(MSE) and not res.refused
    readme = (res.out / "README.md").read_text()
    mine, paper = _table_rows(readme, LR_SET.title), _table_rows(readme, PAPER_SET.title)
    # vs lr, fnn: fnn beats Ft in one of four cells; vs lr-paper, fnn-paper: no baseline of that set does
    assert mine["F1"][3] == "**fails**" and mine["F1"][4].startswith(
        "Ft is not the lowest median MSE in 1 of 4 cells: toy-a 25 %: fnn 0.525 ≤ Ft 1.05"
    ), mine["F1"]
    assert paper["F1"][3] == "**holds**"
    assert paper["F1"][4] == "Ft has the lowest median MSE in all 4 (dataset, fraction) cells"
    assert "lr-paper, fnn-paper, st" in paper["F1"][2] and "lr, fnn, st" in mine["F1"][2]
    # the rule of ranking Ft against every other ranked model gave both tables the same verdict: fnn is on the board
    cell = [e for e in res.entries if e.dataset == "toy-a@v1" and e.fraction == 0.25 and e.ranked]
    ft = next(e for e in cell if e.model == "fm-ft")
    assert min((e for e in cell if e.model != "fm-ft"), key=lambda e: e.median).model == "fnn"
    assert min(e.median for e in cell if e.model != "fm-ft") <= ft.median
    # F2 at 100 %: named, not counted
    for rows in (mine, paper):
        assert "100 % (2 cells): n/a by construction" in rows["F2"][4], rows["F2"]
    assert mine["F2"][4].startswith("Ft is not the narrowest MSE range in 1 of 2 cells: toy-a 25 %: fnn 0.05 ≤ Ft 0.1")
    assert paper["F2"][4].startswith("Ft has the narrowest MSE range in all 2 (dataset, fraction) cells")


# ----------------------------------------------------------------------------- F1 / F2 on entries
def _paper_like(roles: claims.Roles, protocol: str = "p") -> list[Entry]:
    out = []
    for ds in (FIX, HW):
        for f, s in ((0.02, 10.0), (0.1, 3.0), (1.0, 1.0)):
            out += [
                _e(protocol, roles.ft, ds, f, 1.0 * s, 0.9 * s, 1.2 * s, "fine-tuned"),
                _e(protocol, roles.lr, ds, f, 20.0 * s, 10 * s, 40 * s),
                _e(protocol, roles.fnn, ds, f, 5.0 * s, 2 * s, 9 * s),
                _e(protocol, roles.st, ds, f, 3.0 * s, 1.5 * s, 8 * s),
            ]
    return out


def test_a_model_outside_the_baseline_set_is_no_rival_and_never_cited() -> None:
    es = _paper_like(LR_SET) + [e for e in _paper_like(PAPER_SET) if e.model.endswith("-paper")]
    # fm-ft-mech and the first recipe's fm-ft-r1 better than Ft everywhere: no baseline of either set
    # (their range 0: no rival in F2 either)
    for m in ("fm-ft-mech", "fm-ft-r1"):
        es += [_e("p", m, e.dataset, e.fraction, 0.5 * e.median, 0.5 * e.min, 0.5 * e.min, "fine-tuned")
               for e in es if e.model == "fm-ft"]
    for roles in (LR_SET, PAPER_SET):
        got = _claims(es, roles)
        assert got["F1"].verdict == "holds" and got["F2"].verdict == "holds", got["F1"]
    fnn_paper = next(e for e in es if (e.model, e.dataset, e.fraction) == ("fnn-paper", HW, 0.1))
    fnn_paper.median, fnn_paper.min, fnn_paper.max = 2.0, 1.0, 8.0  # beats Ft's 3 at HW 10 %, fnn does not
    assert _claims(es, LR_SET)["F1"].verdict == "holds"
    f1 = _claims(es, PAPER_SET)["F1"]
    assert f1.verdict == "fails" and f1.evidence.endswith("1 of 6 cells: cartpole-hw 10 %: fnn-paper 2 ≤ Ft 3")


def test_f2_at_100_percent_says_the_range_is_over_seeds_only() -> None:
    es = _paper_like(PAPER_SET)
    for e in es:
        if e.model == "lr-paper" and e.fraction == 1.0:
            e.min = e.max = e.median  # a deterministic fit on the one training subset: range 0
    f2 = _claims(es, PAPER_SET)["F2"]
    assert f2.verdict == "holds", f2  # 100 % counts neither way
    assert f2.evidence == (
        "Ft has the narrowest MSE range in all 4 (dataset, fraction) cells; 100 % (2 cells): n/a by construction — "
        "every repeat trains on the whole pool, so the range is over seeds only (lr-paper: 0, a deterministic fit)"
    )
    only_full = [e for e in es if e.fraction == 1.0]
    f2 = _claims(only_full, PAPER_SET)["F2"]
    assert f2.verdict == "not measured" and "below 100 %" in f2.evidence and "n/a by construction" in f2.evidence
    assert _claims(only_full, PAPER_SET)["F1"].verdict == "holds"  # a median at 100 % is a median


# ----------------------------------------------------------------------------- X1 / X2 per recipe
def test_x1_and_x2_are_measured_for_the_second_recipes_pair() -> None:
    es = _paper_like(LR_SET)
    es += [_e("p", "fm-pre", HW, 0.0, 60.0, 60, 60, "zero-shot"),
           _e("p", "fm-pre", PINK, 0.0, 15.0, 15, 15, "zero-shot")]
    es += [_e("p", "fm-pre-mech", HW, 0.0, 44.0, 44, 44, "zero-shot"),
           _e("p", "fm-pre-mech", PINK, 0.0, 16.0, 16, 16, "zero-shot")]
    es += [_e("p", "fm-ft-mech", HW, f, 0.8 * s, 0.7 * s, s, "fine-tuned") for f, s in ((0.02, 10.0), (0.1, 3.0))]
    got = _claims(es, LR_SET)
    assert got["X1"].verdict == "fails" and got["X1"].evidence == (
        "cartpole-random-pink 0 %: fm-pre-mech 16 vs fm-pre 15; cartpole-hw 0 %: fm-pre-mech 44 vs fm-pre 60"
        " — not better on cartpole-random-pink"
    )
    assert got["X1"].test == "median(fm-pre-mech) < median(fm-pre) zero-shot, each dataset with inputs"
    assert got["X2"].verdict == "holds" and got["X2"].evidence == "cartpole-hw 2 %: fm-ft-mech 8 vs fm-ft 10"
    first = _claims(es, claims.FIRST_RECIPE)  # the first recipe's pair has no records here
    assert first["X1"].verdict == "not measured"
    assert first["X1"].evidence == "no records of fm-pre-control or fm-pre-r1 in p"


# ----------------------------------------------------------------------------- zero-shot scores across protocols
def _proto(name: str, *, windows: int = 500, budgets: dict | None = None, c: int = 32) -> Protocol:
    return parse_protocol(
        {"name": name, "c": c, "m": 32, "fractions": [0.02], "repeats": 2, "seed": 0,
         "datasets": [{"id": HW, "max_test_windows": windows}], "budgets": budgets or {"*": {}}},
        where=f"{name}.yaml",
    )


def _two_protocols() -> list[Entry]:
    a = [*_paper_like(claims.FIRST_RECIPE, "a"), _e("a", "persistence", HW, 0.0, 27.4, 27.4, 27.4, "reference", 1),
         _e("a", "fm-pre-r1", HW, 0.0, 69.5, 69.5, 69.5, "zero-shot", 1)]
    b = [_e("b", "persistence", HW, 0.0, 27.4, 27.4, 27.4, "reference", 1),
         _e("b", "fm-pre-control", HW, 0.0, 78.1, 78.1, 78.1, "zero-shot", 1),
         _e("b", "fm-ft-control", HW, 0.02, 1.0, 1.0, 1.0, "fine-tuned")]
    return a + b


def test_a_zero_shot_score_stands_in_where_the_test_windows_are_the_same() -> None:
    es = _two_protocols()
    stand = claims.zero_shot_stand_ins(es, {"a": _proto("a"), "b": _proto("b")})
    assert stand[("a", HW, "fm-pre-control")] == "b" and stand[("b", HW, "fm-pre-r1")] == "a"
    assert ("a", HW, "persistence") not in stand  # a has its own runs
    assert not any(k[2] == "fm-ft-control" for k in stand)  # a fitted model's runs are never borrowed
    x1 = _claims(es, claims.FIRST_RECIPE, "a", stand)["X1"]
    assert x1.verdict == "fails" and x1.evidence == (
        "cartpole-hw 0 %: fm-pre-control (b's record) 78.1 vs fm-pre-r1 69.5 — not better on cartpole-hw"
    )
    assert _claims(es, claims.FIRST_RECIPE, "a")["X1"].verdict == "not measured"  # without stand-ins
    x2 = _claims(es, claims.FIRST_RECIPE, "a", stand)["X2"]
    assert x2.verdict == "not measured" and x2.evidence == "no records of fm-ft-control in a"


@pytest.mark.parametrize(
    "other",
    [
        _proto("b", windows=400),  # other test windows
        _proto("b", c=16),  # another context length
        _proto("b", budgets={"fm-pre-control": {"precision": "bf16"}, "*": {}}),  # other options of the model
    ],
    ids=["max_test_windows", "c", "budget"],
)
def test_no_stand_in_across_protocols_that_score_otherwise(other: Protocol) -> None:
    stand = claims.zero_shot_stand_ins(_two_protocols(), {"a": _proto("a"), "b": other})
    assert ("a", HW, "fm-pre-control") not in stand


def test_no_stand_in_where_a_model_of_both_protocols_scored_differently() -> None:
    es = _two_protocols()
    next(e for e in es if e.protocol == "b" and e.model == "persistence").median = 27.400000001
    assert claims.zero_shot_stand_ins(es, {"a": _proto("a"), "b": _proto("b")}) == {}


# ----------------------------------------------------------------------------- the committed records
@pytest.fixture(scope="module")
def committed() -> list[Entry]:
    frames, kinds = [], {}
    for folder in sorted(p for p in RESULTS.iterdir() if (p / "results.jsonl").exists()):
        sub = load_submission(folder / "submission.yaml")
        kinds[sub.name] = (sub.kind, bool(sub.trained_on_eval_data))
        df = load_results(folder)
        frames.append(df[df["protocol"].isin(["quick", "quick-steps", "ft-budget"])])
    import pandas as pd

    return tables.aggregate(pd.concat(frames, ignore_index=True), kinds)


def _zero_shot_records(protocol: str) -> dict[tuple[str, str], list[tuple]]:
    out: dict[tuple[str, str], list[tuple]] = {}
    for path in sorted(RESULTS.glob("*/results.jsonl")):
        for rec in ResultsFile(path).read():
            if rec["protocol"] == protocol and rec["fraction"] == 0.0:
                key = (rec["model"], rec["dataset"])
                out.setdefault(key, []).append(
                    (rec["repeat"], rec["status"], rec.get("mse"), rec.get("mse_per_step"), rec["dataset_sha256"],
                     rec["c"], rec["m"], rec.get("n_test"), rec.get("checkpoint_sha256"))
                )
    return out


def test_committed_zero_shot_records_are_the_same_in_quick_and_quick_steps() -> None:
    """What the stand-in rule rests on: every zero-shot model run in both protocols scored the same,
    bit for bit, on every dataset (the same windows, weights and dataset sha256)."""
    quick, steps = _zero_shot_records("quick"), _zero_shot_records("quick-steps")
    both = sorted(set(quick) & set(steps))
    assert {m for m, _ in both} >= {"persistence", "parrot", "context-lr", "oracle", "fm-pre-mech"}, both
    for key in both:
        assert sorted(quick[key]) == sorted(steps[key]), key


def test_committed_stand_ins_and_the_two_quick_steps_tables(committed: list[Entry]) -> None:
    protos = {n: load_protocol(n) for n in ("quick", "quick-steps", "ft-budget")}
    stand = claims.zero_shot_stand_ins(committed, protos)
    assert stand[("quick-steps", HW, "fm-pre-control")] == "quick"
    assert stand[("ft-budget", HW, "fm-pre-control")] == "quick"
    x1 = _claims(committed, claims.FIRST_RECIPE, "ft-budget", stand)["X1"]
    assert x1.verdict != "not measured" and "fm-pre-control (quick's record)" in x1.evidence
    assert _claims(committed, LR_SET, "quick-steps", stand)["X1"].verdict != "not measured"
    # each table's F1 counts its own baselines' wins, and cites only them
    for roles in (LR_SET, PAPER_SET):
        f1 = _claims(committed, roles, "quick-steps", stand)["F1"]
        cells = {(e.dataset, e.fraction) for e in committed if e.protocol == "quick-steps" and e.model == roles.ft}
        lost = 0
        steps = [e for e in committed if e.protocol == "quick-steps"]
        for ds, f in cells:
            ft = next(e for e in steps if (e.model, e.dataset, e.fraction) == (roles.ft, ds, f))
            rivals = [e.median for e in steps if e.model in roles.baselines and (e.dataset, e.fraction) == (ds, f)]
            lost += min(rivals) <= ft.median
        assert f1.evidence.startswith(f"Ft is not the lowest median MSE in {lost} of {len(cells)} cells"), f1.evidence
        cited = set(re.findall(r"%: (\S+) ", f1.evidence))
        assert cited and cited <= set(roles.baselines), cited
    mine, paper = (_claims(committed, r, "quick-steps", stand) for r in (LR_SET, PAPER_SET))
    assert mine["F1"].evidence != paper["F1"].evidence and mine["F2"].evidence != paper["F2"].evidence

