"""Fine-tuning throughput of the foundation transformer against this CPU's measured fp32 peak.

    .venv/bin/python perf/bench_finetune.py [--rounds 5] [--paths fp32,bf16,compile,batch64]

What it prints, all measured in the same run on ONE torch thread:

* the CPU's fp32 peak: GFLOP/s of a large matmul (2048 × 2048 × 2048, the best of a few calls);
* for each path of the fm-ft fine-tuning step (the network `fm-3.4m-r2-fit`, windows of 64 steps,
  dynfm's real training step: batch sampling, loss, backward, AdamW) the median step time over
  ``--rounds``, tokens/s, the step's FLOPs (torch's FLOP counter, the count the cost fields use)
  and GFLOP/s, and that as a share of the peak:
  - ``fp32``: the recipe's path on a CPU without native bf16 (this is what ``precision: auto`` runs);
  - ``bf16``: bf16 autocast (what ``auto`` runs on a CPU with AVX-512 BF16 / AMX);
  - ``compile``: the step's loss under ``torch.compile`` (inductor), fp32;
  - ``batch64``: 64 windows a step instead of 16 — a quarter of the steps for the same examples.

The paths are interleaved (A B C D A B …) so that load from other processes hits all alike.
Numbers are printed, never asserted: run it on an otherwise idle machine. Which path may become
the default is decided by validation MSE at equal examples, not by this script (docs/recipe.md).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from dynfm.networks.transformer import DynTransformer, preset
from dynfm.training.config import TrainConfig
from dynfm.training.cost import counted_flops
from dynfm.training.step import TrainingData, sample_batch, training_loss
from dynfm.training.synthetic import damped_oscillators

PATHS = ("fp32", "bf16", "compile", "batch64")


def matmul_peak(n: int = 2048, calls: int = 5) -> float:
    """GFLOP/s of the best of ``calls`` fp32 ``n³`` matmuls: the practical peak of one thread."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    torch.mm(a, b)  # warm-up: allocation, kernel selection
    best = min(_timed(lambda: torch.mm(a, b)) for _ in range(calls))
    return 2 * n**3 / best / 1e9


def _timed(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def make_step(path: str) -> tuple[Callable[[], None], int]:
    """One fine-tuning optimizer step of ``path`` and the tokens it trains on."""
    batch = 64 if path == "batch64" else 16
    cfg = TrainConfig(batch_size=batch, lr=1e-4, seq_len=64, ctx_min=32, ctx_max=32, loss_units="data",
                      precision="bf16" if path == "bf16" else "fp32")
    net = DynTransformer(preset("fm-3.4m-r2-fit"))
    net.train()
    data = TrainingData(damped_oscillators(256, 64, d_x=4, driven=True, seed=0), net.cfg.max_dx, net.cfg.max_du,
                        "benchmark windows")
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr)
    loss_fn = torch.compile(training_loss) if path == "compile" else training_loss
    b = sample_batch(data, 0, cfg)

    def step() -> None:
        loss = loss_fn(net, b, cfg, path == "bf16")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step, batch * 64


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5, help="timed steps per path (default 5)")
    ap.add_argument("--paths", default=",".join(PATHS), help=f"comma-separated, from {', '.join(PATHS)}")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)
    np.random.seed(0)
    paths = [p for p in args.paths.split(",") if p]
    bad = sorted(set(paths) - set(PATHS))
    if bad:
        ap.error(f"--paths: unknown {bad}; known: {', '.join(PATHS)}")
    checker = getattr(torch.cpu, "_is_avx512_bf16_supported", None)
    print(f"torch {torch.__version__}, 1 thread, native bf16: {bool(checker and checker())}")
    peak = matmul_peak()
    print(f"fp32 peak (2048³ matmul, best of 5): {peak:.1f} GFLOP/s")
    steps: dict[str, tuple[Callable[[], None], int, int]] = {}
    for p in paths:
        step, tokens = make_step(p)
        step()  # warm-up (and, for compile, the compilation)
        _, flops = counted_flops(step)
        steps[p] = (step, tokens, flops)
    times: dict[str, list[float]] = {p: [] for p in paths}
    for _ in range(args.rounds):
        for p in paths:
            times[p].append(_timed(steps[p][0]))
    print(f"{'path':<9} {'s/step':>8} {'tokens/s':>9} {'GFLOP/step':>11} {'GFLOP/s':>8} {'of peak':>8}")
    for p in paths:
        _, tokens, flops = steps[p]
        t = statistics.median(times[p])
        gf = flops / t / 1e9
        print(f"{p:<9} {t:8.3f} {tokens / t:9.0f} {flops / 1e9:11.2f} {gf:8.1f} {gf / peak:8.0%}")


if __name__ == "__main__":
    main()
