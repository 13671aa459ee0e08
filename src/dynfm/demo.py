"""``make demo``: the main job on the embedded defaults, end to end, in a few minutes on a laptop.

1. builds the ``small`` preset of every registered dataset (recordings from ``$DYNFM_MIRROR`` or
   upstream) and prints each one's summary;
2. runs the smoke benchmark protocol for the reference models that need no pretraining;
3. rebuilds the leaderboard from the committed results.

Each step says what it does; a step whose layer is not installed is skipped with a message.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def step_datasets() -> None:
    from dynfm.data.build import build_dataset
    from dynfm.data.registry import list_datasets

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
        rows = m.data["summary"]["rows"]
        counts = m.data["summary"].get("counts", {})
        extra = f"; {', '.join(f'{k} {v}' for k, v in sorted(counts.items()))}" if counts else ""
        print(
            f"  {d.spec:<28} {', '.join(f'{k} {v}' for k, v in rows.items())}  "
            f"[{time.perf_counter() - t0:.1f} s]{extra}"
        )


def step_benchmark() -> None:
    print("== 2. smoke benchmark ==")
    try:
        from dynfm.harness.cli import run_protocol  # type: ignore[attr-defined]
    except ImportError:
        print("  harness not available in this build; skipped")
        return
    run_protocol(REPO / "benchmark" / "smoke.yaml", models=["persistence", "lr"], out_root=REPO / "runs" / "demo")


def step_leaderboard() -> None:
    print("== 3. leaderboard ==")
    try:
        from dynfm.leaderboard.cli import build_leaderboard  # type: ignore[attr-defined]
    except ImportError:
        print("  leaderboard not available in this build; skipped")
        return
    build_leaderboard(REPO / "leaderboard")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dynfm.demo", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", choices=["datasets", "benchmark", "leaderboard"], default=None)
    args = ap.parse_args(argv)
    steps = {"datasets": step_datasets, "benchmark": step_benchmark, "leaderboard": step_leaderboard}
    for name, fn in steps.items():
        if args.only in (None, name):
            fn()
    return 0


if __name__ == "__main__":
    sys.exit(main())
