"""A board a reader can trust: built elsewhere without touching the checkout, plots that show the
compared models, a page that renders its prose, tables from the runs' DataFrame, transfer columns.

The plots are checked on the matplotlib figures themselves (axis limits, legend texts and where the
legend lies, line colours), captured as they are saved; docs/submitting.md and the browser test
cover the rest of what a reader sees.
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

from dynfm.cli import main
from dynfm.harness import load_results
from dynfm.leaderboard import cli as lb_cli
from dynfm.leaderboard import front_page, html, plots, tables
from dynfm.leaderboard.cli import build_leaderboard, default_out, portable
from dynfm.leaderboard.tables import Entry
from dynfm.models import catalog
from test_harness_toys import make_results, toy_sha
from test_harness_transfer import USER_MODEL, home, import_rig, write_rig  # noqa: F401 - home is a fixture

REPO = Path(__file__).resolve().parents[1]
ABSOLUTE = re.compile(r"(?<![\w.~$-])/(tmp|home|root|work|Users|var|private)/")


@pytest.fixture(scope="module")
def toy(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    root = tmp_path_factory.mktemp("toy")
    bench, results = make_results(root)
    mp = pytest.MonkeyPatch()
    mp.setenv("DYNFM_BENCHMARK", str(bench))
    yield root, results
    mp.undo()


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    files = (p for p in folder.rglob("*") if p.is_file())
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.stat().st_size) for p in files}


# ----------------------------------------------------------------------------- a board built elsewhere
def test_default_out_is_beside_the_results_never_the_committed_board() -> None:
    assert default_out("leaderboard/results") == Path("leaderboard")
    assert default_out("my-results") == Path("my-results-board")
    assert default_out("runs/x/results/") == Path("runs/x/results-board")
    assert default_out("/data/lab/results") == Path("/data/lab/results-board")


def test_portable_makes_every_path_relative(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DYNFM_HOME", str(tmp_path / "cache"))
    res = tmp_path / "lab" / "results"
    text = (
        f"{res}/lr/results.jsonl: line 3: field 'dataset_sha256': the published manifest "
        f"({REPO}/datasets/x/v1/manifest.json) differs from {tmp_path}/cache/definitions/y/v1/manifest.json; "
        "see /opt/other/place/protocol.yaml; units m/s stay"
    )
    out = portable(text, res)
    assert out.startswith("lr/results.jsonl: line 3")
    assert "(datasets/x/v1/manifest.json)" in out and "$DYNFM_HOME/definitions/y/v1/manifest.json" in out
    assert "…/protocol.yaml" in out and "m/s stay" in out
    assert str(tmp_path) not in out and "/opt/" not in out


def test_build_elsewhere_writes_beside_the_results_and_names_its_source(
    toy: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    _, results = toy
    user = tmp_path / "user"
    mine = user / "my-results"
    shutil.copytree(results, mine)
    # one refused cell, so that a reason (with its path) goes on the board
    path = mine / "st" / "results.jsonl"
    recs = [json.loads(x) for x in path.read_text().splitlines()]
    recs[0]["dataset_sha256"] = "e" * 64
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    monkeypatch.chdir(user)
    monkeypatch.setattr(lb_cli, "validate_folder", _with_toy_sha(lb_cli.validate_folder))
    committed = _tree(REPO / "leaderboard")
    assert main(["leaderboard", "build", "--results-dir", str(mine), "--no-plots"]) == 0  # absolute, no --out
    assert "my-results-board: leaderboard of" in capsys.readouterr().out
    board = user / "my-results-board"
    assert {"README.md", "index.html", "leaderboard.csv"} <= {p.name for p in board.iterdir()}
    assert _tree(REPO / "leaderboard") == committed, "a board of other results touched the committed leaderboard/"
    readme = (board / "README.md").read_text()
    assert "from [`../my-results/*/results.jsonl`](../my-results/)" in readme
    assert "leaderboard/results" not in readme
    assert "../docs/submitting.md" not in readme and "`docs/submitting.md` of dynfm" in readme
    assert "| st | toy | st/results.jsonl: line 1" in readme  # relative to the results folder
    for f in board.rglob("*"):
        if f.suffix in (".md", ".html", ".csv"):
            text = f.read_text()
            assert str(tmp_path) not in text and not ABSOLUTE.search(text), f"{f.name} holds an absolute path"
    for link in re.findall(r"\]\(([^)#]+)\)", readme):  # every link of the page is there
        assert (board / link).exists(), f"README.md links {link}, which is not there"


def _with_toy_sha(validate: Any) -> Any:
    def run(folder: Any, **kw: Any) -> Any:
        kw["current_sha"] = kw.get("current_sha") or toy_sha
        return validate(folder, **kw)

    return run


def test_the_submitting_guide_is_linked_where_it_lies_beside_the_board(toy: tuple[Path, Path], tmp_path: Path) -> None:
    _, results = toy
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "submitting.md").write_text("# how to submit\n")
    build_leaderboard(results, tmp_path / "board", current_sha=toy_sha, make_plots=False)
    assert "[docs/submitting.md](../docs/submitting.md)" in (tmp_path / "board" / "README.md").read_text()


# ----------------------------------------------------------------------------- tables from the DataFrame
def test_the_tables_are_computed_from_the_load_results_frame(toy: tuple[Path, Path], tmp_path: Path) -> None:
    _, results = toy
    res = build_leaderboard(results, tmp_path / "lb", current_sha=toy_sha, make_plots=False)
    kinds = {r.submission.name: (r.submission.kind, bool(r.submission.trained_on_eval_data)) for r in res.used}
    df = load_results(results)
    assert len(df) == sum(len(r.records) for r in res.used)
    assert tables.aggregate(df, kinds) == res.entries
    # the same numbers pandas gives on its own, per (dataset, model, fraction)
    ok = df[df["status"] == "ok"].assign(fraction=lambda d: d["fraction"].astype(float))
    med = ok.groupby(["dataset", "model", "fraction"])["mse"].median()
    for e in res.entries:
        if e.median is not None:
            assert e.median == pytest.approx(med[(e.dataset, e.model, e.fraction)], rel=1e-12)


def test_the_committed_board_reproduces_from_the_committed_results(tmp_path: Path) -> None:
    res = build_leaderboard(REPO / "leaderboard" / "results", tmp_path / "lb", make_plots=False)
    assert not res.refused and not res.partial
    assert (tmp_path / "lb" / "leaderboard.csv").read_bytes() == (REPO / "leaderboard" / "leaderboard.csv").read_bytes()
    mine = (tmp_path / "lb" / "README.md").read_text().split("\n## Protocol", 1)[1]
    committed = (REPO / "leaderboard" / "README.md").read_text().split("\n## Protocol", 1)[1]
    def text(md: str) -> list[str]:  # without the plots (not drawn here) and blank lines
        return [ln for ln in md.splitlines() if ln and not ln.startswith("![")]

    assert text(mine) == text(committed)


def test_models_without_an_ok_run_get_no_row(toy: tuple[Path, Path], tmp_path: Path) -> None:
    _, results = toy
    build_leaderboard(results, tmp_path / "lb", current_sha=toy_sha, make_plots=False)
    section = (tmp_path / "lb" / "README.md").read_text().split("### toy-b@v1", 1)[1].split("\n### ", 1)[0]
    assert "| oracle |" not in section  # the oracle does not apply to toy-b: 0 runs, no row
    assert "no row: `oracle`" in section
    csv_rows = (tmp_path / "lb" / "leaderboard.csv").read_text().splitlines()
    assert any(",toy-b@v1,,oracle," in row for row in csv_rows)  # the long table keeps every entry


# ----------------------------------------------------------------------------- the page
def test_the_page_renders_its_markdown(toy: tuple[Path, Path], tmp_path: Path) -> None:
    _, results = toy
    build_leaderboard(results, tmp_path / "lb", current_sha=toy_sha, make_plots=False)
    page = (tmp_path / "lb" / "index.html").read_text()
    intro = page.split("<h1>", 1)[1].split("<h2>", 1)[0]
    assert "`" not in intro and "**" not in intro and "*vs lr*" not in intro
    assert "<code>reference</code>" in intro and "<em>vs lr</em>" in intro and "<strong>median</strong>" in intro
    assert "<code>lr</code>" in page.split("Win rate:", 1)[1].split("</p>", 1)[0]  # the note under the ranking


def test_inline_markdown_escapes_first() -> None:
    assert html.inline_md("<b>`a*b*`</b> *x* **y** [z](../q.md)") == (
        '&lt;b&gt;<code>a*b*</code>&lt;/b&gt; <em>x</em> <strong>y</strong> <a href="../q.md">z</a>'
    )
    assert html.inline_md("2*3*4 and 5 * 6") == "2*3*4 and 5 * 6"


# ----------------------------------------------------------------------------- plots
BUILTINS = catalog.names()


def test_every_model_of_a_board_has_its_own_colour() -> None:
    assert set(plots.FIXED_COLORS) == set(BUILTINS)
    pal = plots.palette([*BUILTINS, "mine", "yours", "last-value"])
    assert len(set(pal.values())) == len(pal)
    assert plots.palette(["lr", "oracle"]) == {"lr": pal["lr"], "oracle": pal["oracle"]}  # stable across plots
    assert plots.label("fm-pre") == "fm-pre" and plots.label("lr") == "lr"


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures the plot functions save, kept open for inspection."""
    saved: list[Any] = []

    def keep(fig: Any, path: str | Path) -> Path:
        fig.canvas.draw()
        saved.append(fig)
        return Path(path)

    monkeypatch.setattr(plots, "_save", keep)
    return saved


def _e(model: str, f: float, med: float, lo: float, hi: float, kind: str = "from-scratch", n: int = 3) -> Entry:
    return Entry(protocol="quick", dataset="cartpole-fixed-zero@v1", model=model, kind=kind, fraction=f, n=n, n_na=0,
                 median=med, min=lo, max=hi, per_step_median=[med * (1 + k / 10) for k in range(8)])


ENTRIES = [
    _e("oracle", 0.0, 8e-15, 8e-15, 8e-15, "reference", 1),
    _e("fm-pre", 0.0, 1.9, 1.9, 1.9, "zero-shot", 1),
    _e("fnn", 0.02, 0.005, 0.003, 0.009),
    _e("lr", 0.02, 0.15, 0.13, 0.17),
    _e("fm-ft", 0.02, 0.25, 0.23, 0.25, "fine-tuned"),
]


def _legend_outside(fig: Any, legend: Any) -> None:
    box = legend.get_window_extent()
    for ax in fig.axes:
        if ax.get_visible() and ax.axison:
            assert box.x0 >= ax.get_window_extent().x1 - 1, "the legend overlaps an axes"


def test_mse_range_axis_from_the_compared_models_oracle_as_a_floor(figures: list[Any], tmp_path: Path) -> None:
    plots.mse_range_plot(ENTRIES, "quick", "cartpole-fixed-zero@v1", tmp_path / "x.png", repeats=5)
    (fig,) = figures
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert 1e-4 < lo < 0.003 and 1.9 < hi < 100  # the oracle's 8e-15 does not stretch the axis
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts[:4] == ["fm-ft", "fm-pre", "fnn", "lr"] and texts[4].startswith("oracle (8e-15, below the axis")
    title = ax.get_title()
    assert "cartpole-fixed-zero@v1" in title and "protocol quick" in title and "5 repeats" in title
    _legend_outside(fig, ax.get_legend())
    floor = [ln for ln in ax.get_lines() if ln.get_marker() == "v"]
    assert floor and all(lo <= ln.get_ydata()[0] <= hi for ln in floor)  # the marker is on the axis


def test_error_per_step_axis_and_legend(figures: list[Any], tmp_path: Path) -> None:
    plots.error_per_step_plot(ENTRIES, "quick", "cartpole-fixed-zero@v1", tmp_path / "x.png", repeats=5)
    (fig,) = figures
    ax = fig.axes[0]
    assert ax.get_ylim()[0] > 1e-4
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert [t.split(" ")[0] for t in texts] == ["fm-ft", "fm-pre", "fnn", "lr", "oracle"]
    assert "below the axis" in texts[-1]
    assert "protocol quick" in ax.get_title() and "5 repeats" in ax.get_title()
    colours = {ln.get_label().split(" ")[0]: ln.get_color() for ln in ax.get_lines() if ln.get_marker() != "v"}
    assert len(set(colours.values())) == len(colours) == 4
    _legend_outside(fig, ax.get_legend())


def test_trajectory_legend_is_outside_every_panel(figures: list[Any], tmp_path: Path) -> None:
    window = {"window": 0, "x_ctx": [[0.0, 1.0]] * 4, "x_true": [[0.1, 1.1]] * 3}
    recs = [
        {"dataset": "d@v1", "preset": None, "status": "ok", "model": m, "fraction": f,
         "example": {**window, "x_pred": [[0.1 * k, 1.0]] * 3}}
        for k, (m, f) in enumerate([("lr", 1.0), ("oracle", 0.0), ("fm-pre", 0.0)])
    ]
    plots.trajectory_plot(recs, "d@v1", tmp_path / "t.png", protocol="quick")
    (fig,) = figures
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == [
        "context", "true", "fm-pre (0 %)", "lr (100 %)", "oracle (0 %)"
    ]
    _legend_outside(fig, legend)
    assert "protocol quick" in fig._suptitle.get_text()


def _lab(colour: str) -> Any:
    """CIE L*a*b* of an sRGB colour (D65): where a Euclidean distance is what the eye sees."""
    import matplotlib.colors as mc
    import numpy as np

    rgb = np.array(mc.to_rgb(colour))
    lin = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    xyz = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]]) @ lin
    xyz = xyz / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def test_the_paper_baselines_read_as_their_family_and_apart_from_ours() -> None:
    for ours, paper in (("fnn", "fnn-paper"), ("lr", "lr-paper")):
        a, b = plots.style(ours), plots.style(paper)
        assert a.marker == b.marker, "one family, one marker"
        assert a.filled and not b.filled and a.ls == "-" and b.ls != "-", "ours filled and solid, the paper's hollow"
        assert b.marker_kw()["mfc"] == "white" and a.marker_kw()["mfc"] == a.color
    zero_shot = ["fm-pre", "fm-pre-mech", "fm-pre-mech-bounded", "fm-pre-r1", "fm-pre-control"]
    assert len({plots.style(m).marker for m in zero_shot}) == len(zero_shot), "side by side at 0 %: other shapes"
    refs = [m for m in BUILTINS if catalog.builtin_class(m).kind == "reference"]
    assert refs and all(plots.style(m).reference and not plots.style(m).marker for m in refs)


def test_models_that_share_a_board_differ_in_colour_at_a_glance() -> None:
    """The models drawn as points on each committed protocol's plots: every pair at least ΔE 25 apart
    (the former palette had fnn-paper and lr-paper at 17.5, fm-pre-mech and its bounded variant at 17.7)."""
    import numpy as np

    points = {m for m in BUILTINS if not plots.style(m).reference}  # the references are lines, never points
    drawn: dict[str, set[str]] = {}
    for path in sorted((REPO / "leaderboard" / "results").glob("*/results.jsonl")):
        for line in path.read_text().splitlines():
            r = json.loads(line)
            if r.get("status") == "ok" and r.get("model") in points:
                drawn.setdefault(str(r["protocol"]), set()).add(r["model"])
    assert "quick-steps" in drawn and {"fnn", "fnn-paper", "lr", "lr-paper"} <= drawn["quick-steps"]
    for proto, models in drawn.items():
        ms = sorted(models)
        for i, a in enumerate(ms):
            for b in ms[i + 1:]:
                de = float(np.linalg.norm(_lab(plots.color(a)) - _lab(plots.color(b))))
                assert de >= 25, f"{proto}: {a} and {b} are only ΔE {de:.1f} apart"


def test_mse_range_references_are_lines_and_zero_shot_points_stand_apart(figures: list[Any], tmp_path: Path) -> None:
    import numpy as np

    entries = [*ENTRIES, _e("persistence", 0.0, 7.0, 7.0, 7.0, "reference", 1),
               _e("parrot", 0.0, 9.0, 9.0, 9.0, "reference", 1), _e("fm-pre-mech", 0.0, 1.9, 1.9, 1.9, "zero-shot", 1),
               _e("fnn-paper", 0.02, 0.006, 0.004, 0.01)]
    plots.mse_range_plot(entries, "quick", "cartpole-fixed-zero@v1", tmp_path / "x.png", repeats=3)
    (fig,) = figures
    ax = fig.axes[0]
    for value in (7.0, 9.0):  # a horizontal line across the axes (axhline: x from 0 to 1 in axes units)
        lines = [ln for ln in ax.get_lines() if list(ln.get_ydata()) == [value, value]]
        assert len(lines) == 1 and list(lines[0].get_xdata()) == [0, 1] and lines[0].get_marker() in ("", "None")
    points = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 1]
    assert not [p for p in points if p.get_ydata()[0] in (7.0, 9.0)], "a reference is no point among the models"
    at_zero = sorted(float(p.get_xdata()[0]) for p in points if abs(float(p.get_xdata()[0])) < 0.5)
    assert len(at_zero) == 2 and np.diff(at_zero).min() > 0.1  # fm-pre and fm-pre-mech: apart, not stacked
    hollow = [p for p in points if p.get_markerfacecolor() == "white"]
    assert [p.get_color() for p in hollow] == [plots.color("fnn-paper")]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts.index("fnn-paper") < texts.index("persistence (7)")  # the models, then the references


# ----------------------------------------------------------------------------- one's own board
def test_ones_own_results_beside_the_committed_lr_get_their_skill(tmp_path: Path) -> None:
    """docs/submitting.md: a board of one's results alone has no lr; the committed lr folder copied
    beside them validates there (no refusal) and gives the comparison (vs lr)."""
    mine = tmp_path / "my-results"
    for name in ("last-value", "lr"):
        shutil.copytree(REPO / "leaderboard" / "results" / name, mine / name)
    res = build_leaderboard(mine, tmp_path / "board", protocols=["smoke"], make_plots=False)
    assert not res.refused
    (standing,) = [s for s in tables.overall(res.entries) if s.model == "last-value"]
    assert standing.lr_ratio is not None and standing.lr_ratio > 0
    assert "## Protocol `smoke`" in (tmp_path / "board" / "README.md").read_text()


def test_a_test_only_column_counts_in_the_zero_shot_means_only() -> None:
    """The ranking rule the board and docs/submitting.md state: a dataset with no training split is
    one 0 % column, entered only by the models that run at 0 %."""
    def e(model: str, ds: str, f: float, med: float, kind: str) -> Entry:
        return Entry(protocol="p", dataset=ds, model=model, kind=kind, fraction=f, n=1, n_na=0, median=med,
                     min=med, max=med)

    entries = [e("lr", "a@v1", 0.1, 1.0, "from-scratch"), e("fnn", "a@v1", 0.1, 0.5, "from-scratch"),
               e("free", "a@v1", 0.0, 0.8, "training-free"), e("free", "rig@v1", 0.0, 3.0, "training-free")]
    standings = {s.model: s for s in tables.overall(entries)}
    assert standings["free"].n_columns == 2 and standings["fnn"].n_columns == 1
    assert standings["free"].mean_rank == 1.5 and standings["fnn"].mean_rank == 1.0
    assert "test-only dataset" in lb_cli.READING and "counts in their mean and in no trained" in lb_cli.READING


# ----------------------------------------------------------------------------- transfer protocols
def test_transfer_columns_get_their_own_heading_and_their_training_manifest_is_checked(
    tmp_path: Path, home: Path, capsys: pytest.CaptureFixture  # noqa: F811 - the fixture
) -> None:
    import_rig(write_rig(tmp_path / "lab-a", n_runs=6, seed=0), "lab-a", "--val-runs", "1", "--test-runs", "1")
    import_rig(write_rig(tmp_path / "lab-b", n_runs=3, seed=50), "lab-b", "--split-by", "test")
    (tmp_path / "my_model.py").write_text(USER_MODEL)
    proto = tmp_path / "a-to-b.yaml"
    proto.write_text(yaml.safe_dump({
        "name": "a-to-b", "c": 12, "m": 12, "fractions": [1.0], "repeats": 2,
        "datasets": [{"id": "lab-b@v1", "train_on": "lab-a@v1"}], "budgets": {"*": {}},
    }))
    results = tmp_path / "results"
    for model in (f"{tmp_path / 'my_model.py'}:TrainedOnA", "persistence"):
        assert main(["bench", "run", "--model", model, "--protocol", str(proto), "--results-dir", str(results),
                     "--no-progress"]) == 0
    assert main(["leaderboard", "build", "--results-dir", str(results), "--protocol", str(proto), "--no-plots"]) == 0
    readme = (tmp_path / "results-board" / "README.md").read_text()
    assert "### trained on lab-a@v1, tested on lab-b@v1" in readme
    page = (tmp_path / "results-board" / "index.html").read_text()
    assert "trained on lab-a@v1, tested on lab-b@v1 (a-to-b)" in page
    csv = (tmp_path / "results-board" / "leaderboard.csv").read_text()
    assert "a-to-b,lab-b@v1,lab-a@v1,trained-on-a," in csv
    capsys.readouterr()
    # a run trained on another build of lab-a is refused, naming the field and both hashes
    path = results / "trained-on-a" / "results.jsonl"
    recs = [json.loads(x) for x in path.read_text().splitlines()]
    recs[1]["train_dataset_sha256"] = "f" * 64
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main(["leaderboard", "validate", str(results / "trained-on-a"), "--protocol", str(proto)]) == 1
    out = capsys.readouterr().out
    published = home / "definitions" / "lab-a" / "v1" / "manifest.json"
    assert "line 2: field 'train_dataset_sha256'" in out and "f" * 64 in out
    assert hashlib.sha256(published.read_bytes()).hexdigest() in out


def test_budget_caption_says_no_training_for_a_training_free_model() -> None:
    from dynfm.harness.protocol import parse_protocol

    p = parse_protocol({"name": "ft-budget", "c": 32, "m": 32, "fractions": [0.02], "repeats": 2,
                        "datasets": [{"id": "cartpole-fixed-zero@v1"}], "budgets": {"*": {}}}, where="ft-budget.yaml")
    es = [_e("fnn", 0.02, 0.01, 0.005, 0.02), _e("extrapolate", 0.0, 1.0, 1.0, 1.0, "training-free", 1)]
    for e in es:
        e.protocol = "ft-budget"
    table = front_page.budget_table(es, {"ft-budget": p}, "ft-budget", None)
    assert "| `extrapolate` (ft-budget: no training) | training-free |" in table
    assert "| `fnn` (ft-budget: its defaults) |" in table


# ----------------------------------------------------------------------------- the order of the board
def test_the_board_opens_on_the_headline_with_contents_and_the_superseded_protocols_last(tmp_path: Path) -> None:
    """The committed results: quick-steps first, quick / ip02-fewshot / ft-budget marked and last, no
    claims table for smoke, a contents list on both pages that links every protocol."""
    build_leaderboard(REPO / "leaderboard" / "results", tmp_path / "lb", make_plots=False)
    readme = (tmp_path / "lb" / "README.md").read_text()
    order = re.findall(r"^## Protocol `([^`]+)`", readme, flags=re.M)
    headline = front_page.headline_protocol(build_leaderboard(REPO / "leaderboard" / "results", tmp_path / "lb2",
                                                              make_plots=False).entries)
    assert order[0] == headline == "quick-steps"
    superseded = [p for p in order if p in lb_cli.SUPERSEDED]
    assert superseded and order[-len(superseded):] == superseded, order
    for p in superseded:
        heading = next(h for h in readme.splitlines() if h.startswith(f"## Protocol `{p}`"))
        assert f"(superseded by {lb_cli.SUPERSEDED[p]})" in heading
    smoke = readme.split("## Protocol `smoke`", 1)[1].split("\n## ", 1)[0]
    assert "Claims of the paper" not in smoke
    contents = readme.split("Contents:", 1)[1].split("\n## ", 1)[0]
    anchors = re.findall(r"\]\(#([^)]+)\)", contents)
    headings = [lb_cli.gh_anchor(h[3:]) for h in readme.splitlines() if h.startswith("## ")]
    assert len(anchors) >= len(order) and set(anchors) <= set(headings)
    page = (tmp_path / "lb" / "index.html").read_text()
    nav = page.split('<nav class="toc">', 1)[1].split("</nav>", 1)[0]
    ids = re.findall(r'<h2 id="([^"]+)">', page)
    assert set(re.findall(r'href="#([^"]+)"', nav)) == set(ids)
    first = re.search(r'<h2 id="[^"]+">([^<]+)</h2>', page)
    assert first and first.group(1).startswith(f"Protocol {headline} (headline)")


def test_plot_mse_range_defaults_to_the_headline_and_runs_outside_the_checkout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)  # no leaderboard/results here: the checkout's committed results are used
    assert main(["plot", "mse-range", "--dataset", "cartpole-fixed-zero", "--out", "f.png"]) == 0
    assert "of protocol quick-steps" in capsys.readouterr().out
    assert (tmp_path / "f.png").read_bytes()[:4] == b"\x89PNG"
    mine = tmp_path / "mine"
    shutil.copytree(REPO / "leaderboard" / "results" / "lr", mine / "lr")
    assert main(["plot", "mse-range", "--dataset", "cartpole-hw", "--results-dir", str(mine),
                 "--protocol", "quick", "--out", "g.png"]) == 0
    assert (tmp_path / "g.png").exists()
