"""``dynfm plot mse-range``: the paper's MSE-range figure for one dataset, from results folders.

Unlike ``leaderboard build`` it does not insist on validated, complete submissions: a figure of
a run that is still going (or of a model under development) is what one wants to look at.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pandas as pd

from dynfm.harness import load_results
from dynfm.harness.results_file import RESULTS_FILE
from dynfm.harness.submission import FILENAME, SubmissionError, load_submission
from dynfm.leaderboard import front_page, plots, tables
from dynfm.leaderboard.cli import DEFAULT_RESULTS, REPO, protocol_rank
from dynfm.leaderboard.validate import find_submissions


def load_runs(dirs: list[str | Path]) -> tuple[pd.DataFrame, dict[str, tuple[str, bool]]]:
    """(every run of the folders as one `load_results` frame, kind and leakage flag per model).

    A missing or broken submission.yaml counts the model as from-scratch: a plot of work in
    progress needs no finished submission."""
    frames, kinds = [], {}
    for d in dirs:
        for folder in find_submissions(d):
            if (folder / RESULTS_FILE).exists():
                frames.append(load_results(folder))
            try:
                sub = load_submission(folder / FILENAME)
                kinds[sub.name] = (sub.kind, bool(sub.trained_on_eval_data))
            except (FileNotFoundError, SubmissionError):
                kinds.setdefault(folder.name, ("from-scratch", False))
    frames = [f for f in frames if not f.empty]
    return (pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()), kinds


def default_results() -> list[Path]:
    """The committed results: ``leaderboard/results`` here, else the checkout's that dynfm runs from.

    So that ``dynfm plot mse-range --dataset X`` works from any folder, as the README shows it."""
    for cand in (Path(DEFAULT_RESULTS), REPO / DEFAULT_RESULTS):
        if cand.is_dir():
            return [cand]
    raise FileNotFoundError(
        f"{DEFAULT_RESULTS}: no such folder here, and dynfm does not run from a checkout that has one; "
        "pass --results-dir DIR (a results folder, or a folder of them)"
    )


def cmd_mse_range(args: argparse.Namespace) -> int:
    runs, kinds = load_runs(args.results or default_results())
    entries = tables.aggregate(runs, kinds)
    wanted = args.dataset
    keys = sorted({(e.protocol, e.dataset) for e in entries})
    match = [
        (p, d)
        for p, d in keys
        if (args.protocol in (None, p)) and (d == wanted or d.split("@")[0] == wanted or d.split("+")[0] == wanted)
    ]
    if not match:
        have = ", ".join(f"{d} ({p})" for p, d in keys) or "none"
        raise KeyError(
            f"no results for dataset {wanted!r}{' in protocol ' + args.protocol if args.protocol else ''}; have: {have}"
        )
    if len(match) > 1 and args.protocol is None:
        # The headline protocol first, as the leaderboard orders them (superseded ones last, a preset
        # after the full dataset); the others are named so that a user can ask for one.
        headline = front_page.headline_protocol(entries)
        match.sort(key=lambda pd: (protocol_rank(pd[0], headline), "+" in pd[1], pd[1]))
        others = ", ".join(f"{d} ({p})" for p, d in match[1:])
        print(f"{wanted}: plotting {match[0][1]} of protocol {match[0][0]} (also: {others}; pass --protocol)")
        match = match[:1]
    if len(match) > 1:
        raise ValueError(f"dataset {wanted!r} matches {match}: give the full id@version[+preset]")
    proto, ds = match[0]
    out = Path(args.out or f"{ds.replace('@', '-').replace('+', '-')}-{proto}-mse-range.png")
    plots.mse_range_plot(entries, proto, ds, out, title=args.title, colors=plots.palette({e.model for e in entries}))
    print(f"wrote {out}")
    return 0


def register(subparsers: Any) -> None:
    """Add ``mse-range`` to ``dynfm plot``."""
    p = subparsers.add_parser(
        "mse-range", help="MSE range over repeats per model and data fraction (paper Fig. 4-5)", description=__doc__
    )
    p.add_argument("--dataset", required=True, help="dataset id (e.g. cartpole-fixed-zero, or id@v1+small)")
    p.add_argument(
        "--results-dir",
        "--results",
        dest="results",
        nargs="+",
        default=None,
        metavar="DIR",
        help=f"results folders, or folders of them (default {DEFAULT_RESULTS}, here or in dynfm's checkout)",
    )
    p.add_argument(
        "--protocol",
        help="protocol name when the results hold several (default: the board's first, the headline, e.g. quick-steps)",
    )
    p.add_argument("--out", help="PNG path (default <dataset>-<protocol>-mse-range.png)")
    p.add_argument("--title")
    p.set_defaults(func=cmd_mse_range)
