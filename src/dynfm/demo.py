"""``make demo``: the main job on the embedded defaults, end to end, in a few minutes on a laptop.

1. builds the ``small`` preset of every registered dataset (recordings from ``$DYNFM_MIRROR`` or
   upstream) and prints each one's summary;
2. runs the smoke protocol live for four models that need no long training (persistence, lr,
   parrot and the shipped fm-pre checkpoint, the second recipe's), into ``runs/demo/`` (a rerun resumes);
3. validates the committed results (``leaderboard/results/``) against the published manifests
   and protocols, renders the leaderboard and the README's results block from them into
   ``runs/demo/`` and says whether they reproduce the committed ``leaderboard/`` and README
   byte for byte.

The demo never writes a tracked file: on a fresh clone ``git status`` is clean after it. If the
committed results cannot be validated it exits non-zero with the reasons, instead of rendering
a board that silently lacks them. Publishing the board is `dynfm leaderboard build --readme
README.md` (``make publish``), a maintainer's step.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from dynfm.cli import main as cli
from dynfm.data.build import build_dataset
from dynfm.data.registry import list_datasets

REPO = Path(__file__).resolve().parents[2]


def step_datasets() -> None:
    print("== 1. datasets (small presets) ==")
    for d in list_datasets():
        if "small" not in d.presets:
            print(f"  {d.spec}: no small preset, skipped")
            continue
        t0 = time.perf_counter()
        try:
            m = build_dataset(d.spec, preset="small", progress=False)
        except (OSError, ValueError, KeyError) as exc:
            print(f"  {d.spec}: not built: {exc}")
            continue
        order = {"train": 0, "val": 1, "test": 2}
        rows = dict(sorted(m.data["summary"]["rows"].items(), key=lambda kv: (order.get(kv[0], 9), kv[0])))
        counts = m.data["summary"].get("counts", {})
        extra = f"; {', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}" if counts else ""
        print(
            f"  {d.spec:<28} {', '.join(f'{k} {v}' for k, v in rows.items())}  "
            f"[{time.perf_counter() - t0:.1f} s]{extra}"
        )


def step_benchmark() -> None:
    """A small live run: the smoke protocol for the models that train in seconds."""
    out = REPO / "runs" / "demo"
    print(f"== 2. live smoke benchmark (results in {out.relative_to(REPO)}/) ==")
    for model in ("persistence", "lr", "parrot", "fm-pre"):
        rc = cli(["bench", "run", "--model", model, "--protocol", "smoke", "--results-dir", str(out), "--no-progress"])
        if rc != 0:
            raise SystemExit(f"demo: bench run --model {model} failed with exit code {rc}")


def step_leaderboard(out: Path | None = None) -> list[str]:
    """Validate the committed results and render the board from them into ``out`` (seconds).

    Returns the committed files the rendering does not reproduce (empty: the committed board is
    what the committed results give). Raises SystemExit when a results folder or protocol cell is
    refused (``--strict``): the reasons are printed, nothing is written."""
    out = out or REPO / "runs" / "demo"
    board = out / "leaderboard"
    print(f"== 3. leaderboard: validate leaderboard/results/, render into {_rel(board)}/ ==")
    out.mkdir(parents=True, exist_ok=True)
    readme = out / "README.md"
    shutil.copyfile(REPO / "README.md", readme)
    rc = cli(["leaderboard", "build", "--results-dir", str(REPO / "leaderboard" / "results"),
              "--out", str(board), "--readme", str(readme), "--strict",
              "--links-as", str(REPO / "leaderboard")])
    if rc != 0:
        raise SystemExit(
            f"demo: the committed results in {_rel(REPO / 'leaderboard' / 'results')}/ do not validate (reasons "
            "above); nothing was rendered and no tracked file was touched. Check them with "
            "`dynfm leaderboard validate leaderboard/results`."
        )
    differ = []
    for name in ("README.md", "leaderboard.csv", "index.html"):
        mine, committed = board / name, REPO / "leaderboard" / name
        if not committed.exists() or mine.read_bytes() != committed.read_bytes():
            differ.append(f"leaderboard/{name}")
    if readme.read_bytes() != (REPO / "README.md").read_bytes():  # the copy differs only if its block does
        differ.append("README.md (results block)")
    if differ:
        print(f"  the committed {', '.join(differ)} differ from what the committed results give: a maintainer "
              "runs `dynfm leaderboard build --readme README.md` to publish them")
    else:
        print("  reproduces the committed leaderboard/ and README results block byte for byte")
    print(f"  open {board / 'index.html'}")
    return differ


def how_to_run() -> str:
    """Where the tools are: `make demo` installs into ``.venv``, which is not on a shell's PATH.

    Without this line every README command after the demo would fail with "command not found"."""
    bindir = Path(sys.executable).parent
    dynfm = bindir / "dynfm"
    if not dynfm.exists():  # run from a source tree without an install (PYTHONPATH=src)
        return ("== next: install dynfm (`make install`, or `pip install -e .`) to get the `dynfm` command; "
                "`dynfm --help` lists every command")
    activate = bindir / "activate"
    lines = [f"== next: the dynfm command is {_rel(dynfm)} (not on PATH): run `{_rel(dynfm)} --help`"]
    if activate.exists():
        lines.append(f"   or `source {_rel(activate)}` once per shell, then `dynfm …` and `python -c 'import dynfm'` "
                     "work as the README writes them")
    return "\n".join(lines)


def _rel(p: Path) -> str:
    try:
        return str(p.relative_to(REPO))
    except ValueError:
        return str(p)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dynfm.demo", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=["datasets", "benchmark", "leaderboard"], default=None)
    args = ap.parse_args(argv)
    steps = {"datasets": step_datasets, "benchmark": step_benchmark, "leaderboard": step_leaderboard}
    for name, fn in steps.items():
        if args.only in (None, name):
            fn()
    print(how_to_run())
    return 0


if __name__ == "__main__":
    sys.exit(main())
