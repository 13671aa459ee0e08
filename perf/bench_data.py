"""Benchmark of the data layer (issue: package, format, registry, RKHS corpora). Prints its figures.

1. Generation speed of the default ``rkhs-pretrain`` config on one core (one process, one BLAS
   thread): kept trajectories per second, and the ratio to a straightforward per-trajectory,
   per-step NumPy loop run on the same config in the same run.
2. Loading a 20,000-trajectory split (L = 64, d_x = 4) from Parquet into torch tensors.
3. Peak resident memory of building a 1,000,000-trajectory corpus (streamed shards), measured
   in a child process.
4. ``rkhs-mech``: generation speed of one 50,000-row shard (kept trajectories per second per core,
   from the process's CPU time, and per wall-clock second), the build counters (candidates,
   diverged and dropped, rejected by TV, dropped by bin balancing), the input effect (how much
   flipping the future inputs moves the true trajectory, relative to its variance) against
   ``rkhs-control``'s, and the peak memory of its full build (1,000,000 + 10,000 + 10,000).

Usage: ``python perf/bench_data.py [--skip-million] [--naive N] [--only rkhs-mech]``. Uses a
private ``DYNFM_HOME`` under /tmp unless one is set.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402


def naive_generate(cfg: dict, n_keep: int, seed: int = 0) -> tuple[int, float]:
    """The straightforward implementation: one trajectory at a time, one Euler step at a time."""
    from dynfm.data.builders.rkhs import validate_generator

    g = validate_generator(cfg)
    L = cfg["schema"]["L"]
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    t0 = time.perf_counter()
    c = g["context"]
    while len(kept) < n_keep:
        d = int(rng.choice(g["d_x"]))
        n = g["n_support"]
        support = rng.uniform(g["x_min"], g["x_max"], size=(n, d))
        ell = rng.uniform(*g["lengthscale"])
        gram = g["sigma2"] * np.exp(-((support[:, None] - support[None]) ** 2).sum(-1) / (2 * ell**2))
        alpha = rng.standard_normal((d, n)) * g["sigma_alpha"]
        for i in range(d):
            target = rng.uniform(g["norm_min"], g["norm_max"])
            alpha[i] *= target / math.sqrt(alpha[i] @ gram @ alpha[i])
        x = np.zeros((L, d))
        x[0] = rng.uniform(g["x_min"], g["x_max"], size=d)
        ok = True
        for k in range(L - 1):
            kvec = g["sigma2"] * np.exp(-((x[k] - support) ** 2).sum(-1) / (2 * ell**2))
            x[k + 1] = x[k] + g["dt"] * (alpha @ kvec)
            if not np.all(np.isfinite(x[k + 1])) or np.abs(x[k + 1]).max() > g["x_guard"]:
                ok = False
                break
        if not ok:
            continue
        tv = np.linalg.norm(np.diff(x, axis=0), axis=1)
        tv_all, tv_c, tv_p = tv.sum(), tv[: c - 1].sum(), tv[c:].sum()
        if g["tv_min"] <= tv_all <= g["tv_max"] and abs(tv_c - tv_p) <= g["tv_delta"]:
            kept.append(x)
    elapsed = time.perf_counter() - t0
    # the bin balancing keeps 1 / oversample of the selected trajectories, as the fast path does
    return int(len(kept) / g["oversample"]), elapsed


def bench_generation(naive_n: int) -> None:
    from dynfm.data.builders import BuildContext, ShardSpec
    from dynfm.data.builders.rkhs import RKHSBuilder
    from dynfm.data.registry import resolve

    cfg = resolve("rkhs-pretrain").resolved_config()
    builder = RKHSBuilder()
    ctx = BuildContext(cache_dir=tempfile.gettempdir())
    n = 50_000
    builder.build_shard(cfg, ShardSpec("train", 0, seed=1, n=2000), ctx)  # warm-up
    t0 = time.perf_counter()
    data = builder.build_shard(cfg, ShardSpec("train", 0, seed=2, n=n), ctx)
    fast = time.perf_counter() - t0
    fast_rate = len(data) / fast
    kept, slow = naive_generate(cfg, naive_n)
    slow_rate = kept / slow
    print("generation, default rkhs-pretrain config, one core")
    print(f"  vectorized shard: {len(data)} kept trajectories in {fast:.2f} s = {fast_rate:,.0f} traj/s "
          f"(candidates {data.counts['candidates']}, rejected by TV {data.counts['rejected_tv']}, "
          f"dropped by bin balancing {data.counts['rebalance_dropped']})")
    print(f"  naive per-trajectory per-step loop: {kept} kept in {slow:.2f} s = {slow_rate:,.0f} traj/s")
    print(f"  speed-up: {fast_rate / slow_rate:.1f}x   (targets: >= 10,000 traj/s per core, >= 20x)")


def bench_load() -> None:
    import dynfm
    from dynfm.data.build import build_dataset

    m = build_dataset("rkhs-pretrain", preset="bench20k", progress=False)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        ts = dynfm.load_dataset("rkhs-pretrain", split="train", preset="bench20k")
        tensors = ts.to_torch()
        times.append(time.perf_counter() - t0)
    size = sum(f["bytes"] for f in m.files_of("train")) / 1e6
    print("loading a 20,000-trajectory split from Parquet into torch tensors (sha256 check included)")
    print(f"  x {tuple(tensors['x'].shape)}, u {tuple(tensors['u'].shape)}, {size:.1f} MB on disk; "
          f"median of 5: {np.median(times):.3f} s, best {min(times):.3f} s   (target <= 0.5 s)")


def bench_million(dataset: str = "rkhs-pretrain") -> None:
    code = (
        "import json, os, resource, time;"
        "from dynfm.data.build import build_dataset;"
        "t=time.perf_counter();"
        f"m=build_dataset({dataset!r}, progress=False, force=True);"
        "print(m.data['summary']['rows']['train'], time.perf_counter()-t);"
        "print(json.dumps(m.data['summary']['counts']))"
    )
    t0 = time.perf_counter()
    # a fresh child per corpus: RUSAGE_CHILDREN would report the largest child so far
    wrapper = (
        "import resource, subprocess, sys;"
        f"r = subprocess.run([sys.executable, '-c', {code!r}], capture_output=True, text=True, check=True);"
        "print(r.stdout, end='');"
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", wrapper], capture_output=True, text=True, check=True)
    lines = out.stdout.split("\n")
    rows, secs = lines[0].split()
    counts = json.loads(lines[1])
    peak = int(lines[2]) / 1024  # KiB -> MiB on Linux
    print(f"building the default {dataset} corpus (1,000,000 + 10,000 + 10,000 trajectories, shards of 50,000)")
    print(f"  {int(rows):,} train rows in {float(secs):.0f} s (wall {time.perf_counter() - t0:.0f} s); "
          f"peak RSS of the build process {peak:,.0f} MiB   (target < 4,096 MiB)")
    print(f"  build counters: {counts}")


def _effect(x: np.ndarray, u: np.ndarray, params: list[str], columns: dict, rows: np.ndarray) -> np.ndarray:
    from dynfm.data.builders.rkhs_mech import input_effect

    cols = {k: (v[rows] if isinstance(v, np.ndarray) else [v[i] for i in rows]) for k, v in columns.items()}
    return input_effect(x[rows], u[rows], [params[i] for i in rows], cols)


def bench_mech(n_effect: int = 300) -> None:
    """Generation speed, counters and the input effect of ``rkhs-mech`` (see the module docstring)."""
    from dynfm.data.builders import BuildContext, ShardSpec, get_builder
    from dynfm.data.registry import resolve

    cfg = resolve("rkhs-mech").resolved_config()
    builder = get_builder(cfg["builder"])
    ctx = BuildContext(cache_dir=tempfile.gettempdir())
    n = 50_000
    builder.build_shard(cfg, ShardSpec("train", 0, seed=1, n=2000), ctx)  # warm-up
    t0, c0 = time.perf_counter(), time.process_time()
    data = builder.build_shard(cfg, ShardSpec("train", 0, seed=2, n=n), ctx)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    c = data.counts
    print("generation, default rkhs-mech config, one core (one process, one BLAS thread)")
    print(f"  one shard: {len(data):,} kept trajectories in {cpu:.2f} s CPU = {len(data) / cpu:,.0f} traj/s per core "
          f"({wall:.2f} s wall = {len(data) / wall:,.0f} traj/s; the two differ when other jobs share the cores)   "
          f"(target >= 10,000 per core)")
    print(f"  candidates {c['candidates']:,}: diverged and dropped {c['diverged']:,} "
          f"({c['diverged'] / c['candidates']:.1%}), rejected by TV {c['rejected_tv']:,}, "
          f"dropped by bin balancing {c['rebalance_dropped']:,}")
    x_clean = data.columns["x_clean"].reshape(len(data), data.x.shape[1], -1)
    rows = np.flatnonzero(data.columns["d_u"] > 0)[:n_effect]
    eff = _effect(x_clean, data.u, data.params, data.columns, rows)
    ccfg = resolve("rkhs-control").resolved_config()
    ctrl = get_builder(ccfg["builder"]).build_shard(ccfg, ShardSpec("train", 0, seed=2, n=n_effect), ctx)
    eff_c = _effect(ctrl.x, ctrl.u, ctrl.params, ctrl.columns, np.arange(len(ctrl)))
    print(f"input effect: MSE between 32-step rollouts from the same clean state x[31] under u and under -u, "
          f"divided by the trajectory's per-channel variance ({len(rows)} rows with inputs)")
    for name, e in (("rkhs-mech", eff), ("rkhs-control", eff_c)):
        q1, med, q3 = np.quantile(e, [0.25, 0.5, 0.75])
        print(f"  {name:13s} median {med:.3g} (IQR {q1:.3g} - {q3:.3g}); rows above 0.1: {np.mean(e > 0.1):.0%}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--skip-million", action="store_true", help="skip the 1,000,000-trajectory memory run")
    ap.add_argument("--naive", type=int, default=1000, help="trajectories the naive loop must select")
    ap.add_argument("--only", choices=["rkhs-mech"], help="run only this corpus's part")
    args = ap.parse_args()
    os.environ.setdefault("DYNFM_HOME", os.path.join(tempfile.gettempdir(), "dynfm-bench-home"))
    print(json.dumps({"DYNFM_HOME": os.environ["DYNFM_HOME"], "cpu_count": os.cpu_count()}))
    if args.only != "rkhs-mech":
        bench_generation(args.naive)
        bench_load()
        if not args.skip_million:
            bench_million()
    bench_mech()
    if not args.skip_million:
        bench_million("rkhs-mech")
    print(f"benchmark process peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:,.0f} MiB")


if __name__ == "__main__":
    main()
