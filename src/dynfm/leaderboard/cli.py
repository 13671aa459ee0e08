"""``dynfm leaderboard validate DIR`` and ``dynfm leaderboard build``.

``build`` validates every ``leaderboard/results/<name>/`` folder, leaves out (and lists, with the
reason, in its output and on the board) each refused protocol cell — one submission's runs of
one protocol — or whole folder, and renders from the rest; it writes nothing, and exits 1, when
nothing is left to rank (an empty board never replaces the published one) or, with ``--strict``,
when anything was refused. It renders: ``leaderboard/README.md``,
``leaderboard/leaderboard.csv``, ``leaderboard/index.html`` and ``leaderboard/plots/``. Everything
it writes is derived from the results files; rerunning it on the same results gives the same
tables.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dynfm import __version__
from dynfm.harness.protocol import Protocol, load_protocol, protocol_loader
from dynfm.leaderboard import claims as claims_mod
from dynfm.leaderboard import front_page, tables
from dynfm.leaderboard import html as html_mod
from dynfm.leaderboard import plots as plots_mod
from dynfm.leaderboard import stats as stats_mod
from dynfm.leaderboard.validate import Report, find_submissions, validate_folder

PROTOCOL_ORDER = ("paper", "quick", "ip02-fewshot", "ft-budget", "smoke")
STATS_HEADER = ["win rate [95 % CI]", f"skill vs {tables.LR} [95 % CI]"]


@dataclass
class BuildResult:
    out: Path
    valid: list[Report] = field(default_factory=list)  # every protocol cell valid
    partial: list[Report] = field(default_factory=list)  # some protocol cells left out
    refused: list[Report] = field(default_factory=list)  # nothing of the folder is used
    entries: list[tables.Entry] = field(default_factory=list)
    written: list[Path] = field(default_factory=list)
    nothing_written: str = ""  # why the build wrote nothing (strict, or nothing left to rank)

    @property
    def used(self) -> list[Report]:
        return self.valid + self.partial

    def exclusions(self) -> list[tuple[str, str, str]]:
        """(results folder, protocol or "whole folder", first reason (+ count)) of everything left out."""
        def first(errs: list[str]) -> str:
            return errs[0] + (f" (+{len(errs) - 1} more)" if len(errs) > 1 else "")

        out = []
        for r in self.refused + self.partial:
            if r.folder_errors or not r.cell_errors:
                out.append((r.folder.name, "whole folder", first(r.errors)))
                continue
            out += [(r.folder.name, p, first(r.cell_errors[p])) for p in r.refused_protocols]
        return out

    def __str__(self) -> str:
        if self.nothing_written:
            return f"{self.out}: nothing written: {self.nothing_written}"
        s = (
            f"{self.out}: leaderboard of {len(self.used)} submission(s) "
            f"({len(self.entries)} model × dataset × fraction entries); wrote {len(self.written)} files"
        )
        ex = self.exclusions()
        if ex:
            s += f"; left out {len(ex)}: " + ", ".join(f"{f} ({p})" for f, p, _ in ex)
        return s


def _proto_order(names: set[str]) -> list[str]:
    return sorted(names, key=lambda n: (PROTOCOL_ORDER.index(n) if n in PROTOCOL_ORDER else 99, n))


def _state_names(dataset_key: str) -> list[str] | None:
    try:
        from dynfm.data import registry

        return list(registry.resolve(dataset_key.split("+")[0]).config["schema"]["state_names"])
    except Exception:  # noqa: BLE001 - a label is a nicety, never a reason to fail
        return None


def _write_atomic(path: Path, text: str) -> Path:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


READING = (
    "Scores are the paper's MSE: the mean over the horizon of the squared Euclidean state error, averaged "
    "over test windows. Per model and data fraction: the **median** over repeats, the **[min, max]** range "
    "over repeats (the paper's robustness measure: narrower is more robust), the IQR, mean ± std, "
    "**skill** = 1 − median / median(lr) at the same fraction (zero-shot: lr at the smallest fraction), "
    "and the **rank** by median within the fraction column. Zero-shot models run at 0 % and compete in "
    "every column; `reference` models (persistence, parrot, the oracle with the true simulator) are shown "
    "for scale and never ranked. The overall ranking is the mean rank over all (dataset, fraction) "
    "columns; *vs lr* is the geometric mean of median / median(lr) (< 1 beats linear regression). Beside them, "
    "as fev-bench reports: the pairwise **win rate** and the **skill score** (1 − geometric mean of the "
    "clipped ratio to lr), each with a bootstrap 95 % interval (see the note under each ranking)."
)


def build_leaderboard(
    results_dir: str | Path = "leaderboard/results",
    out_dir: str | Path = "leaderboard",
    *,
    protocols: list[str] | None = None,
    make_plots: bool = True,
    protocol_loader: Callable[[str], Protocol] = load_protocol,
    current_sha: Callable[[str, str | None], str | None] | None = None,
    readme: str | Path | None = None,
    strict: bool = False,
) -> BuildResult:
    """Validate, aggregate and render; see the module docstring for what is written.

    With ``strict``, a refused folder stops the build before anything is written, so the committed
    leaderboard is never replaced by one that silently lacks a submission."""
    out = Path(out_dir)
    res = BuildResult(out=out)
    folders = find_submissions(results_dir) if Path(results_dir).exists() else []
    for f in folders:
        rep = validate_folder(f, protocol_loader=protocol_loader, current_sha=current_sha)
        (res.valid if rep.ok else res.partial if rep.usable else res.refused).append(rep)
    if strict and (res.refused or res.partial):
        res.nothing_written = f"--strict, and {len(res.exclusions())} results folder(s) or protocol cell(s) refused"
        return res
    subs = [(r.submission, r.valid_records) for r in res.used]
    entries = tables.aggregate(subs)
    if protocols:
        entries = [e for e in entries if e.protocol in protocols]
    if not entries and (res.refused or res.partial):
        res.nothing_written = (
            "every results folder or protocol cell was refused; an empty board would replace the published one"
        )
        return res
    out.mkdir(parents=True, exist_ok=True)
    res.entries = entries
    standings = tables.overall(entries)
    all_records = [rec for r in res.used for rec in r.valid_records]
    kinds = {r.submission.name: (r.submission.kind, bool(r.submission.trained_on_eval_data)) for r in res.used}
    fev = {
        (m.protocol, m.model): m
        for m in stats_mod.compute([rec for rec in all_records if not protocols or rec["protocol"] in protocols], kinds)
    }
    proto_names = _proto_order({e.protocol for e in entries})

    md = [
        "# dynfm leaderboard",
        "",
        "Generated by `dynfm leaderboard build` from `leaderboard/results/*/results.jsonl` — do not edit by "
        "hand. Interactive version: [`index.html`](index.html); all numbers: [`leaderboard.csv`](leaderboard.csv). "
        "To add a model, see [docs/submitting.md](../docs/submitting.md).",
        "",
        READING,
        "",
    ]
    sections: list[html_mod.Section] = []
    plots_dir = out / "plots"
    for proto in proto_names:
        p_obj = next((r.protocols[proto] for r in res.valid if proto in r.protocols), None)
        desc = f" — {p_obj.description}" if p_obj and p_obj.description else ""
        ptitle = f"Protocol `{proto}`{desc}"
        md += [f"## {ptitle}", ""]
        if p_obj:
            md += [
                f"c = {p_obj.c}, m = {p_obj.m}, fractions {', '.join(tables.pct(f) for f in p_obj.fractions)} "
                f"(+ 0 % zero-shot), {p_obj.repeats} repeat(s); protocol sha256 `{p_obj.sha256[:16]}…`.",
                "",
            ]
        rows = [s for s in standings if s.protocol == proto]
        head = ["#", "model", "kind", "mean rank", "columns", "datasets", "vs lr", *STATS_HEADER]
        body, vals = [], []
        for s in rows:
            st = fev.get((proto, s.model))
            body.append(
                [
                    str(s.position),
                    s.model,
                    s.kind,
                    f"{s.mean_rank:.2f}",
                    str(s.n_columns),
                    str(s.n_datasets),
                    tables.fmt(s.lr_ratio),
                    stats_mod.interval(st.win_rate, st.win_lo, st.win_hi) if st else "–",
                    stats_mod.interval(st.skill, st.skill_lo, st.skill_hi) if st else "–",
                ]
            )
            vals.append(
                [s.position, None, None, s.mean_rank, s.n_columns, s.n_datasets, s.lr_ratio,
                 st.win_rate if st else None, st.skill if st else None]
            )
        md += ["### Overall ranking", "", tables.md_table(head, body) if body else "_no ranked models_", ""]
        if body:
            md += [f"_{stats_mod.NOTE}_", ""]
        sec = html_mod.Section(title=f"Protocol {proto}{desc}")
        sec.tables.append(("Overall ranking", html_mod.Table(head, body, vals, css_id=f"overall-{proto}")))
        if body:
            sec.tables.append(("", html_mod.Table(["note"], [[stats_mod.NOTE]], css_id=f"overall-note-{proto}")))

        cl = claims_mod.evaluate(entries, proto)
        chead = ["", "finding (PAPER.md)", "test", "verdict", "evidence"]
        cbody = [[c.id, c.finding, c.test, c.verdict, c.evidence] for c in cl]
        md += [
            "### Claims of the paper",
            "",
            tables.md_table(chead, [[r[0], r[1], r[2], f"**{r[3]}**", r[4]] for r in cbody]),
            "",
        ]
        sec.tables.append(
            (
                "Claims of the paper",
                html_mod.Table(
                    chead,
                    cbody,
                    cell_classes=[["", "", "", c.verdict.replace(" ", "-"), ""] for c in cl],
                    css_id=f"claims-{proto}",
                ),
            )
        )
        sections.append(sec)

        for ds in sorted({e.dataset for e in entries if e.protocol == proto}):
            fr_head, wide, detail = tables.dataset_tables(entries, proto, ds)
            dsec = html_mod.Section(title=f"{ds} ({proto})")
            whead = ["model", "kind", *fr_head]
            md += [
                f"### {ds}",
                "",
                "Median MSE [min, max] over repeats:",
                "",
                tables.md_table(whead, wide),
                "",
                "<details><summary>details</summary>",
                "",
                tables.md_table(tables.DETAIL_HEADER, detail),
                "",
                "</details>",
                "",
            ]
            mine = [e for e in entries if e.protocol == proto and e.dataset == ds]
            dvals = [
                [
                    None,
                    None,
                    e.fraction,
                    e.n,
                    e.median,
                    e.max - e.min if e.median is not None else None,
                    (e.q3 - e.q1) if e.median is not None else None,
                    e.mean,
                    e.skill,
                    e.rank,
                ]
                for e in sorted(mine, key=lambda e: (e.fraction, e.rank or 999, e.median or float("inf")))
            ]
            dsec.tables.append(("", html_mod.Table(tables.DETAIL_HEADER, detail, dvals, css_id=f"ds-{proto}-{ds}")))
            if make_plots:
                stem = plots_dir / proto / ds.replace("@", "-").replace("+", "-")
                figs: list[tuple[str, Path]] = []
                try:
                    figs.append(
                        (
                            "MSE range over repeats (median marked)",
                            plots_mod.mse_range_plot(entries, proto, ds, f"{stem}-mse-range.png"),
                        )
                    )
                    figs.append(
                        (
                            "error per horizon step",
                            plots_mod.error_per_step_plot(entries, proto, ds, f"{stem}-error-per-step.png"),
                        )
                    )
                    did, _, preset = ds.partition("+")
                    recs = [r for r in all_records if r.get("protocol") == proto]
                    figs.append(
                        (
                            "predicted vs true, one test window",
                            plots_mod.trajectory_plot(
                                recs, did, f"{stem}-trajectory.png", preset=preset or None, state_names=_state_names(ds)
                            ),
                        )
                    )
                except ValueError as exc:
                    print(f"dynfm leaderboard build: {ds} ({proto}): a plot was skipped: {exc}", file=sys.stderr)
                res.written += [p for _, p in figs]
                dsec.images = figs
                md += [f"![{cap}](plots/{p.relative_to(plots_dir).as_posix()})" for cap, p in figs] + [""]
            sections.append(dsec)

    ex = res.exclusions()
    if ex:
        md += [
            "## Left out",
            "",
            "`dynfm leaderboard validate` refused these results (a protocol cell is one submission's runs of one "
            "protocol; the submission's other protocols are listed above):",
            "",
            tables.md_table(["results folder", "left out", "first reason"], [list(x) for x in ex]),
            "",
        ]
        sections.append(
            html_mod.Section(
                title="Left out",
                tables=[("", html_mod.Table(["results folder", "left out", "first reason"], [list(x) for x in ex]))],
            )
        )
    if not proto_names:
        md += ["_No valid results yet._", ""]
    md += [f"_Built with dynfm {__version__}._", ""]
    res.written.append(_write_atomic(out / "README.md", "\n".join(md)))
    csv_path = out / "leaderboard.csv"
    tables.write_csv(entries, csv_path, extra={k: stats_mod.csv_fields(v) for k, v in fev.items()})
    res.written.append(csv_path)
    page = html_mod.render_page(
        "dynfm leaderboard",
        "Foundation models of dynamical systems: scores of the dynfm benchmark protocols. " + READING.replace("**", ""),
        sections,
        footer=f"Built with dynfm {__version__} by dynfm leaderboard build.",
    )
    res.written.append(_write_atomic(out / "index.html", page))
    if readme is not None:
        protos = {k: v for r in res.used for k, v in r.protocols.items()}
        if front_page.update_readme(readme, front_page.render(entries, standings, all_records, protos)):
            res.written.append(Path(readme))
    return res


def cmd_validate(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    folders = []
    for d in args.dirs:
        folders += find_submissions(d)
    bad = 0
    _, loader = protocol_loader(args.protocol)  # protocol files outside benchmark/, by path
    for f in folders:
        rep = validate_folder(f, protocol_loader=loader)
        print(rep)
        bad += not rep.ok
    print(
        f"validated {len(folders)} results folder(s) in {time.perf_counter() - t0:.1f} s against the published "
        f"manifests and protocols of this repository: {len(folders) - bad} valid, {bad} with problems"
    )
    return 1 if bad else 0


def cmd_build(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    names, loader = protocol_loader(args.protocol)  # names, or files outside benchmark/
    res = build_leaderboard(
        args.results_dir,
        args.out,
        protocols=names,
        protocol_loader=loader,
        make_plots=not args.no_plots,
        readme=args.readme,
        strict=args.strict,
    )
    for r in res.refused + res.partial:
        print(r, file=sys.stderr)
    if res.nothing_written:
        print(res, file=sys.stderr)
        return 1
    print(f"{res} [{time.perf_counter() - t0:.1f} s]")
    return 0


def register(subparsers: Any) -> None:
    """Add ``validate`` and ``build`` to ``dynfm leaderboard``."""
    p = subparsers.add_parser(
        "validate",
        help="check results folders before they are ranked",
        description=__doc__.split("\n\n")[0] + "\n\n" + (validate_folder.__doc__ or ""),
    )
    p.add_argument("dirs", nargs="+", metavar="DIR", help="leaderboard/results/<name> (or leaderboard/results)")
    p.add_argument("--protocol", nargs="+", metavar="FILE", help="protocol files not in benchmark/ (by path)")
    p.set_defaults(func=cmd_validate)
    b = subparsers.add_parser(
        "build",
        help="render README.md, leaderboard.csv, index.html and plots from results",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    b.add_argument("--results-dir", default="leaderboard/results")
    b.add_argument("--out", default="leaderboard", help="where README.md, index.html, plots/ go")
    b.add_argument("--protocol", nargs="+", help="only these protocols: names or files (default: all found)")
    b.add_argument("--no-plots", action="store_true")
    b.add_argument(
        "--readme",
        default=None,
        metavar="FILE",
        help="also rewrite the results block of FILE (e.g. README.md): headline, claims, IP02, budget-study tables",
    )
    b.add_argument(
        "--strict", action="store_true", help="if any results folder or protocol cell is refused, write nothing, exit 1"
    )
    b.set_defaults(func=cmd_build)
