"""Zero-shot sanity check of pretrained checkpoints on validation windows (never test windows).

    .venv/bin/python perf/bench_zero_shot.py [--models fm-pre-r1 fm-pre-control] [--n 1000]

Prints, per dataset with a validation split, the MSE (the paper's: mean over the horizon of the
squared Euclidean error) of each model and of persistence on the first N validation windows,
c = 32, m = 32. ``--fit-clamp C …`` adds, for every model with an in-context fit, its score with
the fit's rollout bounded at ±C context stds. With ``--flip-inputs`` a second table gives each
model's MSE with the future inputs flipped in sign and zeroed, and the ratio true / flipped: a
model that uses its inputs has a ratio well below 1 wherever the inputs move the system. It is
what a model card quotes right after training; the leaderboard's numbers come from the test
windows through `dynfm bench run`.
Validation windows only, so that looking at these numbers while choosing a checkpoint cannot
tune anything on the test set.
"""

from __future__ import annotations

import argparse

import numpy as np

DATASETS = ("cartpole-fixed-zero@v1", "cartpole-random-pink@v1", "furuta-qube-hw@v1", "cartpole-hw@v1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["fm-pre-r1", "fm-pre-control"])
    ap.add_argument("--n", type=int, default=1000, help="validation windows per dataset (first N)")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--datasets", nargs="+", default=list(DATASETS), help="ids with a validation split")
    ap.add_argument("--flip-inputs", action="store_true", help="also score with the future inputs flipped / zeroed")
    ap.add_argument(
        "--checkpoint",
        nargs="+",
        default=[],
        metavar="LABEL=DIR",
        help="also score the weights in DIR (zero-shot, as fm-pre does), under the column LABEL",
    )
    ap.add_argument(
        "--fit-clamp",
        nargs="+",
        type=float,
        default=[],
        metavar="C",
        help="also score every model with an in-context fit with the fit's rollout bounded at ±C context "
        "stds (TransformerConfig.fit_clamp), as column MODEL@C: the bounded-fit probe of docs/recipe.md",
    )
    args = ap.parse_args()

    import dataclasses

    import torch

    import dynfm
    from dynfm import models

    if args.threads:
        torch.set_num_threads(args.threads)
    makers = {name: (lambda name=name: models.get(name)) for name in args.models}
    for item in args.checkpoint:
        label, _, folder = item.partition("=")
        if not folder:
            raise SystemExit(f"--checkpoint {item!r}: expected LABEL=DIR")
        makers[label] = lambda folder=folder: models.get("fm-pre", checkpoint=folder, predict_batch_size=256)
    if any(not c > 0 for c in args.fit_clamp):
        raise SystemExit(f"--fit-clamp {args.fit_clamp}: every bound must be > 0")
    preds = {}
    for name, make in makers.items():
        preds[name] = make()
        cfg = getattr(preds[name], "cfg", None)
        for c in args.fit_clamp if cfg is not None and cfg.context_fit else ():
            probe = make()  # the same weights, the fit's rollout bounded at ±c
            probe.cfg = probe.model.cfg = dataclasses.replace(cfg, fit_clamp=c)
            preds[f"{name}@{c:g}"] = probe
    preds["persistence"] = models.get("persistence")
    for name, m in preds.items():
        sha = getattr(m, "checkpoint_sha256", None)
        if sha:
            print(f"{name}: weights sha256 {sha[:16]}…")
    width = {n: max(16, len(n) + 2) for n in preds}  # a long model name keeps its column apart
    header = f"{'dataset (val windows)':<34}" + "".join(f"{n:>{width[n]}}" for n in preds)
    print(header)
    flips: list[str] = []
    for ds in args.datasets:
        val = dynfm.load_dataset(ds, split="val", progress=False)
        xc, uc, uf, xf = (a[: args.n] for a in val.windows(32, 32))
        row = f"{ds + f' ({len(xc)})':<34}"
        for name, m in preds.items():
            mse = float(((m.predict(xc, uc, uf) - xf) ** 2).sum(-1).mean())
            row += f"{mse:>{width[name]}.4g}"
            if args.flip_inputs and name != "persistence":
                flipped = float(((m.predict(xc, uc, -uf) - xf) ** 2).sum(-1).mean())
                zeroed = float(((m.predict(xc, uc, np.zeros_like(uf)) - xf) ** 2).sum(-1).mean())
                flips.append(
                    f"{ds:<28}{name:<22}{mse:>12.4g}{flipped:>12.4g}{zeroed:>12.4g}{mse / max(flipped, 1e-30):>14.3f}"
                )
        print(row)
    if flips:
        print(
            f"\n{'dataset (val windows)':<28}{'model':<22}{'true u':>12}{'flipped u':>12}{'zero u':>12}"
            f"{'true/flipped':>14}"
        )
        print("\n".join(flips))


if __name__ == "__main__":
    main()
