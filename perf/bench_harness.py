"""Harness figures (a benchmark, not a timed test): run ``python perf/bench_harness.py``.

1. **Harness overhead per run, excluding fit**, for 2,000 test windows (target ≤ 0.2 s): a
   model whose ``fit`` and ``predict`` cost nothing, run through the real runner (a child
   process per run, batching, shape/NaN checks, scoring, an fsynced record); overhead = wall
   time of the matrix − the model's own fit and predict time, per run. Data are in memory, so
   this is the harness alone, not the data layer.
2. **``dynfm bench run --model all --protocol smoke``** wall time, end to end as CI runs it
   (target ≤ 3 minutes), in a fresh results folder; datasets are built first (timed apart) if
   the cache lacks them.

``--skip-smoke`` prints only the first figure.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from dynfm.data.trajectory import TrajectorySet  # noqa: E402
from dynfm.harness.protocol import parse_protocol  # noqa: E402
from dynfm.harness.results_file import ResultsFile  # noqa: E402
from dynfm.harness.runner import run_benchmark  # noqa: E402

N_TEST, L, DX = 2000, 64, 4
_SETS: dict[str, TrajectorySet] = {}


class Trivial:
    """Costs nothing: predicts the last context state."""

    name = "trivial"
    kind = "from-scratch"

    def fit(self, train, val, *, seed):  # noqa: ANN001, ANN201
        pass

    def predict(self, x_ctx, u_ctx, u_future):  # noqa: ANN001, ANN201
        return np.repeat(x_ctx[:, -1:, :], u_future.shape[1], axis=1)


def _loader(spec: str, split: str = "train", *, fraction=None, repeat=None, preset=None, **_):  # noqa: ANN001, ANN202
    if split not in _SETS:
        rng = np.random.default_rng({"train": 0, "val": 1, "test": 2}[split])
        n = N_TEST if split == "test" else 64
        x = np.cumsum(rng.normal(0, 0.1, (n, L, DX)), axis=1).astype(np.float32)
        _SETS[split] = TrajectorySet.from_arrays(x, None, 0.02, meta={"dataset": spec, "manifest_sha256": "0" * 64})
    return _SETS[split]


def overhead(runs: int) -> tuple[float, float]:
    proto = parse_protocol(
        {"name": "overhead", "c": 32, "m": 32, "fractions": [1.0], "repeats": runs, "batch_size": 1024,
         "timeouts": {"fit_s": 600, "predict_s": 600}, "datasets": [{"id": "bench-windows@v1"}]},
        "overhead",
    )
    for split in ("train", "val", "test"):
        _loader("bench-windows@v1", split)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_benchmark(f"{Path(__file__).resolve()}:Trivial", proto, results_dir=tmp, progress=False,
                      loader=_loader)
        wall = time.perf_counter() - t0
        recs = ResultsFile(Path(tmp) / "trivial" / "results.jsonl").read()
    assert len(recs) == runs and all(r["status"] == "ok" and r["n_test"] == N_TEST for r in recs)
    model = sum(r["fit_seconds"] + r["predict_seconds"] for r in recs)
    return (wall - model) / runs, sum(r["predict_seconds"] for r in recs) / runs


def smoke() -> tuple[float, float, dict[str, dict[str, int]]]:
    from dynfm.harness.protocol_files import load_protocol

    proto = load_protocol(REPO / "benchmark" / "smoke.yaml")
    env = {**os.environ, "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    t0 = time.perf_counter()
    for d in proto.datasets:  # build what the cache lacks, timed apart from the benchmark
        subprocess.run([sys.executable, "-c", "import sys; from dynfm.data.api import load_dataset as l; "
                        "l(sys.argv[1], 'test', preset=sys.argv[2] or None, progress=False)", d.id, d.preset or ""],
                       check=True, env=env, cwd=REPO)
    data_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "dynfm.cli", "bench", "run", "--model", "all", "--protocol",
                               "smoke", "--results-dir", tmp, "--no-progress"],
                              env=env, cwd=REPO, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        counts: dict[str, dict[str, int]] = {}
        for folder in sorted(Path(tmp).iterdir()):
            for line in (folder / "results.jsonl").read_text().splitlines():
                st = json.loads(line)["status"]
                counts.setdefault(folder.name, {}).setdefault(st, 0)
                counts[folder.name][st] += 1
    if proc.returncode not in (0, 1):
        print(proc.stdout[-3000:], proc.stderr[-3000:], file=sys.stderr)
        raise SystemExit(f"bench run failed with exit code {proc.returncode}")
    return wall, data_s, counts


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20, help="runs for the overhead figure")
    ap.add_argument("--skip-smoke", action="store_true")
    args = ap.parse_args()
    per_run, pred = overhead(args.runs)
    print(f"harness overhead per run (excluding fit), {N_TEST} test windows: {per_run:.3f} s "
          f"(target <= 0.2 s; model predict itself {pred * 1000:.1f} ms; mean of {args.runs} runs)")
    if not args.skip_smoke:
        wall, data_s, counts = smoke()
        summary = "; ".join(f"{m}: " + ", ".join(f"{n} {s}" for s, n in sorted(c.items())) for m, c in counts.items())
        print(f"dynfm bench run --model all --protocol smoke: {wall:.1f} s wall (target <= 180 s; "
              f"dataset builds/cache checks before it: {data_s:.1f} s) [{summary}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
