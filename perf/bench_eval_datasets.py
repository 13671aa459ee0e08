"""Benchmark of the evaluation datasets (issue 3). Prints its figures; not a timed test.

1. Building ``cartpole-random-pink@v1`` — 24,000 trajectories of 64 steps — on one core: the
   builder alone (simulation, pink noise, params) and the whole ``build_dataset`` (plus Parquet,
   fraction subsets, stats, manifest). Target: ≤ 10 s.
2. Processing all 2,570 ``cartpole-hw`` runs (read from the mirror, sha256-verified, windowed):
   the builder alone and the whole ``build_dataset``. Target: ≤ 30 s.

One core: the process is pinned to one CPU (where the OS allows) and BLAS to one thread.
Usage: ``python perf/bench_eval_datasets.py [--mirror DIR]``; a private ``DYNFM_HOME``
under /tmp is used unless one is set.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402


def _pin_one_core() -> str:
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return "not pinned (no sched_setaffinity)"


def builder_only(spec: str, mirror: Path | None) -> tuple[float, int]:
    """Seconds and rows for plan + every build_shard, in one process."""
    from dynfm.data import cache
    from dynfm.data.builders import BuildContext, get_builder
    from dynfm.data.registry import resolve

    cfg = resolve(spec).resolved_config()
    ctx = BuildContext(cache_dir=cache.home(), mirror=mirror, offline=mirror is not None)
    b = get_builder(cfg["builder"])
    t0 = time.perf_counter()
    rows = sum(len(b.build_shard(cfg, s, ctx)) for s in b.plan(cfg, ctx))
    return time.perf_counter() - t0, rows


def full_build(spec: str, mirror: Path | None) -> float:
    from dynfm.data.build import build_dataset

    t0 = time.perf_counter()
    build_dataset(spec, force=True, progress=False, mirror=mirror, offline=mirror is not None)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    repo = Path(__file__).resolve().parents[1]
    default_mirror = os.environ.get("DYNFM_MIRROR") or str(repo.parent / "shared" / "mirror")
    ap.add_argument("--mirror", default=default_mirror, help="upstream mirror ($DYNFM_MIRROR or ../shared/mirror)")
    args = ap.parse_args()
    os.environ.setdefault("DYNFM_HOME", tempfile.mkdtemp(prefix="dynfm-bench-"))
    print(f"one core: {_pin_one_core()}; DYNFM_HOME={os.environ['DYNFM_HOME']}")

    t_b, n = builder_only("cartpole-random-pink@v1", None)
    t_f = full_build("cartpole-random-pink@v1", None)
    print(f"cartpole-random-pink@v1: {n} trajectories x 64 steps: builder {t_b:.2f} s, "
          f"full build (Parquet + manifest) {t_f:.2f} s  [target <= 10 s]")

    mirror = Path(args.mirror)
    if not mirror.is_dir():
        print(f"cartpole-hw: skipped, no mirror at {mirror} (set DYNFM_MIRROR)")
        return
    from dynfm.data.registry import resolve

    n_runs = len(resolve("cartpole-hw@v1").config["upstream"])
    t_b, n = builder_only("cartpole-hw@v1", mirror)
    t_f = full_build("cartpole-hw@v1", mirror)
    print(f"cartpole-hw@v1: {n_runs} runs -> {n} windows: processing {t_b:.2f} s, "
          f"full build (Parquet + manifest) {t_f:.2f} s  [target <= 30 s]")


if __name__ == "__main__":
    main()
