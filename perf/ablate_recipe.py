"""Ablation of the transformer recipe on validation windows only (never test windows).

    .venv/bin/python perf/ablate_recipe.py [--size st|fm] [--steps 300] [--variants r1 steps ...]
        [--datasets cartpole-fixed-zero@v1 ...] [--fraction 0.02] [--n 500] [--threads 1] [--out FILE]
        [--batch-size 16] [--val-every 50]   (overrides for every variant: the protocol's fine-tuning budget)

Each variant changes one thing of the first recipe (``r1``), or all of them (``r2``); every variant
is fitted on the protocol's training subset (fraction, repeat 0) and its validation split, then
scored on the first N validation windows at c = 32, m = 32: the benchmark's MSE (squared error
summed over the state dimensions, mean over the horizon), the step-0 MSE (``mse_per_step[0]``)
and persistence's, the optimizer steps run, the wall time, and the MSE of the same weights
decoded autoregressively (``decode="autoregressive"``: one state at a time, fed back). ``--size st`` trains st-200k from
scratch (cheap); ``--size fm`` fine-tunes released weights (default: the first recipe's ``fm-pre-r1``;
``--checkpoint baselines/fm-pre`` for the second recipe's): its architecture is the checkpoint's,
except an option a variant adds that can be grown onto trained weights (``context_fit``: its new
input columns start at zero, so step 0 computes what the weights did).

What ships is what this table supports; docs/recipe.md holds the committed table.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np

DATASETS = ("cartpole-fixed-zero@v1", "cartpole-random-pink@v1", "furuta-qube-hw@v1", "cartpole-hw@v1")

# The first recipe's training options for st (what `st` shipped with), at a step budget.
R1_TRAIN: dict[str, Any] = {
    "lr": 1e-3,
    "batch_size": 64,
    "warmup_steps": 100,
    "min_lr_ratio": 0.1,
    "weight_decay": 0.05,
    "val_every": 100,
    "patience": 5,
    "ckpt_every": 10**9,
}


def variants(steps: int, size: str) -> dict[str, tuple[dict[str, Any], dict[str, Any], bool]]:
    """name -> (training options, architecture options, standardize)."""
    base = {**R1_TRAIN, "steps": steps, "epochs": None}
    if size == "fm":
        base.update(lr=1e-4, weight_decay=0.01, warmup_steps=50, state_noise=0.05)
    sched = {"warmup_frac": 0.05, "patience": None, "val_every": max(1, steps // 6)}
    mse = {"huber_delta": None, "loss_units": "data", "val_metric": "mse"}
    ctx = {"ctx_min": 32, "ctx_max": 32, "seq_len": 64}
    arch_all = {"residual": True, "level_scale": True}
    r2_3e3 = {**base, **sched, **mse, **ctx, "lr": 3e-3}
    bound = {"fit_clamp": 3.0, "fit_clamp_forced_only": True}
    out = {
        "r1": (base, {}, False),
        "schedule": ({**base, **sched}, {}, False),
        "mse-pool": ({**base, **sched, **mse}, {}, True),
        "ctx32": ({**base, **sched, **mse, **ctx}, {}, True),
        "horizon-loss": ({**base, **sched, **mse, **ctx, "loss_positions": "horizon"}, {}, True),
        "residual": ({**base, **sched, **mse, **ctx}, {"residual": True}, True),
        "level-scale": ({**base, **sched, **mse, **ctx}, {"level_scale": True}, True),
        "r2": ({**base, **sched, **mse, **ctx}, arch_all, True),
        "r2-lr3e-4": ({**base, **sched, **mse, **ctx, "lr": 3e-4}, arch_all, True),
        "r2-lr3e-3": (r2_3e3, arch_all, True),
        "r2-fm-lr1e-4": ({**base, **sched, **mse, **ctx, "lr": 1e-4}, {}, True),
        "r2-fm-lr3e-4": ({**base, **sched, **mse, **ctx, "lr": 3e-4}, {}, True),
        "r2-fm-lr1e-3": ({**base, **sched, **mse, **ctx, "lr": 1e-3}, {}, True),
        "r2-fm-lr3e-3": (r2_3e3, {}, True),
        # the in-context least-squares feature (`context_fit`): st from scratch with it; fm grown to
        # it at fine-tuning (its input columns start at zero)
        "r2-fit": ({**base, **sched, **mse, **ctx}, {**arch_all, "context_fit": True}, True),
        "r2-fit-lr3e-3": (r2_3e3, {**arch_all, "context_fit": True}, True),
        "r2-fm-fit-lr1e-3": ({**base, **sched, **mse, **ctx, "lr": 1e-3}, {"context_fit": True}, True),
        "r2-fm-fit-lr3e-3": (r2_3e3, {"context_fit": True}, True),
        # the weights' moving average (`ema_decay`; ramped in as min(decay, (1 + t) / (10 + t))): the
        # step-0 error grows with the peak learning rate (the fm grid); does averaging take it back?
        "r2-fit-lr3e-3-ema": ({**r2_3e3, "ema_decay": 0.99}, {**arch_all, "context_fit": True}, True),
        "r2-fm-fit-lr3e-3-ema": ({**r2_3e3, "ema_decay": 0.99}, {"context_fit": True}, True),
        "r2-fm-fit-lr3e-3-ema95": ({**r2_3e3, "ema_decay": 0.95}, {"context_fit": True}, True),
        # the step-0 gap on random-pink: no masking of context states; the loss on the horizon only
        "r2-fit-lr3e-3-nomask": ({**r2_3e3, "mask_rate": 0.0}, {**arch_all, "context_fit": True}, True),
        "r2-fit-lr3e-3-horizon": ({**r2_3e3, "loss_positions": "horizon"}, {**arch_all, "context_fit": True}, True),
        "r2-fm-fit-lr3e-3-nomask": ({**r2_3e3, "mask_rate": 0.0}, {"context_fit": True}, True),
        # the fit's one-step prediction as the next-state base where a state is observed (`fit_gate`)
        "r2-fitgate-lr3e-3": (r2_3e3, {**arch_all, "context_fit": True, "fit_gate": True}, True),
        "r2-fm-fitgate-lr3e-3": (r2_3e3, {"context_fit": True, "fit_gate": True}, True),
        # the fit's rollout bounded at ±3 context stds where the inputs vary (`fm-pre-mech-bounded`'s)
        "r2-fitbound-lr3e-3": (r2_3e3, {**arch_all, "context_fit": True, **bound}, True),
        "r2-fm-fitbound-lr3e-3": (r2_3e3, {"context_fit": True, **bound}, True),
    }
    return out


def mse_of(pred: np.ndarray, true: np.ndarray) -> tuple[float, float]:
    se = ((pred - true) ** 2).sum(-1)
    return float(se.mean()), float(se[:, 0].mean())


def _cell(g: dict[str, Any]) -> str:
    ar = g.get("val_mse_autoregressive")
    return f"{g['val_mse']:.4g} ({g['val_mse_step0']:.3g})" + ("" if ar is None else f" AR {ar:.4g}")


def report(path: str) -> str:
    """The Markdown table of a ``--out`` file: a row per variant, per dataset val MSE and step-0 MSE."""
    rows = [json.loads(line) for line in open(path) if line.strip()]
    datasets = list(dict.fromkeys(r["dataset"] for r in rows))
    names = list(dict.fromkeys(r["variant"] for r in rows))
    cell = {(r["variant"], r["dataset"]): r for r in rows}
    head = "| variant | " + " | ".join(d.split("@")[0] for d in datasets) + " | steps | s per fit |"
    lines = [head, "|" + "---|" * (len(datasets) + 3)]
    persist = {d: next(r for r in rows if r["dataset"] == d) for d in datasets}
    lines.append(
        "| persistence | "
        + " | ".join(f"{persist[d]['persistence_mse']:.4g} ({persist[d]['persistence_step0']:.3g})" for d in datasets)
        + " | 0 | 0 |"
    )
    for n in names:
        got = [cell.get((n, d)) for d in datasets]
        vals = " | ".join("" if g is None else _cell(g) for g in got)
        done = [g for g in got if g is not None]
        steps = max(int(g["fit"].get("steps", 0)) for g in done)
        secs = sum(g["wall_s"] for g in done) / len(done)
        lines.append(f"| `{n}` | {vals} | {steps} | {secs:.0f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", default=None, metavar="FILE", help="print the Markdown table of an --out file")
    ap.add_argument("--size", choices=["st", "fm"], default="st")
    ap.add_argument("--steps", type=int, default=300, help="optimizer steps per fit (the same for every variant)")
    ap.add_argument("--variants", nargs="+", default=None)
    ap.add_argument("--batch-size", type=int, default=None, help="override every variant's batch size")
    ap.add_argument("--val-every", type=int, default=None, help="override every variant's validation interval")
    ap.add_argument("--datasets", nargs="+", default=list(DATASETS))
    ap.add_argument("--fraction", type=float, default=0.02)
    ap.add_argument("--n", type=int, default=500, help="validation windows per dataset (first N)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--checkpoint", default=None, help="--size fm: weights to fine-tune (default: fm-pre-r1's)")
    ap.add_argument("--out", default=None, help="append one JSON line per fit to this file")
    args = ap.parse_args()
    if args.report:
        print(report(args.report))
        return

    import torch

    import dynfm
    from dynfm.models.foundation import FMFinetunedR1
    from dynfm.models.small_transformer import SmallTransformerR1

    torch.set_num_threads(args.threads)
    table = variants(args.steps, args.size)
    names = args.variants or list(table)
    unknown = sorted(set(names) - set(table))
    if unknown:
        raise SystemExit(f"unknown variants {unknown}; known: {', '.join(table)}")
    print(f"{'variant':<14}{'dataset':<26}{'val MSE':>10}{'step-0':>10}{'persist.':>10}{'steps':>7}{'s':>7}{'AR':>10}")
    for ds in args.datasets:
        train = dynfm.load_dataset(ds, split="train", fraction=args.fraction, repeat=0, progress=False)
        val = dynfm.load_dataset(ds, split="val", progress=False)
        xc, uc, uf, xf = (a[: args.n] for a in val.windows(32, 32))
        p_mse, p0 = mse_of(np.repeat(xc[:, -1:], xf.shape[1], axis=1), xf)
        for name in names:
            train_kw, arch, std = table[name]
            train_kw = {**train_kw, **({"batch_size": args.batch_size} if args.batch_size else {})}
            train_kw = {**train_kw, **({"val_every": args.val_every} if args.val_every else {})}
            if args.size == "st":
                model = SmallTransformerR1(model_overrides=arch, standardize=std, **train_kw)
            else:  # fm: a variant's architecture option (context_fit) is grown onto the weights
                model = FMFinetunedR1(args.checkpoint, standardize=std, grow=arch or None, **train_kw)
            t0 = time.perf_counter()
            model.fit(train, val, seed=0)
            wall = time.perf_counter() - t0
            info = model.fit_info() or {}
            v, v0 = mse_of(model.predict(xc, uc, uf), xf)
            model.decode = "autoregressive"  # the same weights, decoded one state at a time
            v_ar, _ = mse_of(model.predict(xc, uc, uf), xf)
            model.decode = "direct"
            print(
                f"{name:<14}{ds.split('@')[0]:<26}{v:>10.4g}{v0:>10.4g}{p0:>10.4g}"
                f"{info.get('steps', 0):>7}{wall:>7.0f}{v_ar:>10.4g}",
                flush=True,
            )
            if args.out:
                row = {
                    "variant": name,
                    "size": args.size,
                    "dataset": ds,
                    "fraction": args.fraction,
                    "val_mse": v,
                    "val_mse_step0": v0,
                    "val_mse_autoregressive": v_ar,
                    "persistence_mse": p_mse,
                    "persistence_step0": p0,
                    "fit": info,
                    "wall_s": round(wall, 1),
                    "train": train_kw,
                    "arch": arch,
                    "standardize": std,
                }
                with open(args.out, "a") as f:
                    f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
