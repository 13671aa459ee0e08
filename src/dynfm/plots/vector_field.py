"""Figure 3 of the paper: sampled 2-d RKHS vector fields with a trajectory of each.

``dynfm plot vector-field`` samples fields with a dataset's generator config (so the picture
shows exactly the distribution the corpus is drawn from) and draws, per panel, the streamlines
of ``f`` over ``[x_min, x_max]²`` and one Euler trajectory from a random start.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dynfm.data.builders.rkhs import simulate_batch, validate_generator
from dynfm.data.registry import resolve
from dynfm.systems.rkhs import evaluate


def plot_vector_fields(spec: str, out: Path, n: int = 4, seed: int = 0) -> Path:
    import matplotlib  # heavy; and the backend must be chosen before pyplot is imported

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    cfg = resolve(spec).resolved_config()
    if cfg.get("builder") != "rkhs":
        # a vector field over [x_min, x_max]² is a picture of a first-order field x' = f(x); the
        # second-order corpus (rkhs-mech) has its own figure of sample trajectories in its card
        raise ValueError(
            f"{spec}: vector-field plots are for first-order RKHS corpora (config.yaml builder: rkhs), "
            f"this dataset's builder is {cfg.get('builder')!r}; its card's figure shows sample trajectories"
        )
    g = validate_generator(cfg)
    g = {**g, "d_x": [2]}
    if g["actions"] is not None:
        g = {**g, "actions": None}  # the picture shows f(x, u = 0)
    rng = np.random.default_rng(seed)
    L = cfg["schema"]["L"]
    sim = simulate_batch(rng, g, n, L, 2, 1)
    lo = min(g["x_min"], float(sim["x"][:, :, :2].min()))
    hi = max(g["x_max"], float(sim["x"][:, :, :2].max()))
    grid = np.linspace(lo, hi, 25, dtype=np.float32)
    gx, gy = np.meshgrid(grid, grid)
    pts = np.stack([gx.ravel(), gy.ravel()], 1)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.2), constrained_layout=True)
    for k, ax in enumerate(np.atleast_1d(axes)):
        P = pts.shape[0]
        f = evaluate(
            pts,
            np.repeat(sim["support"][k : k + 1], P, 0),
            np.repeat(sim["alpha"][k : k + 1], P, 0),
            np.full(P, sim["ell"][k]),
            float(g["sigma2"]),
        )
        ax.streamplot(
            gx, gy, f[:, 0].reshape(gx.shape), f[:, 1].reshape(gx.shape), color="0.6", density=0.8, linewidth=0.7
        )
        ax.plot(sim["x"][k, :, 0], sim["x"][k, :, 1], "-", color="C3", lw=1.8)
        ax.plot(sim["x"][k, 0, 0], sim["x"][k, 0, 1], "o", color="C3")
        ax.scatter(sim["support"][k, :, 0], sim["support"][k, :, 1], s=8, color="C0", zorder=3)
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_title(f"‖f‖ = {sim['norm'][k, 0]:.2f}, {sim['norm'][k, 1]:.2f}; l = {sim['ell'][k]:.2f}", fontsize=8)
        ax.set_xlabel("$x_1$")
    np.atleast_1d(axes)[0].set_ylabel("$x_2$")
    fig.suptitle(
        f"{cfg['id']}: sampled vector fields (grey), support points (blue), one Euler trajectory (red)", fontsize=9
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def _cmd(args: argparse.Namespace) -> int:
    out = plot_vector_fields(args.dataset, Path(args.output), n=args.n, seed=args.seed)
    print(f"wrote {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("vector-field", help="sampled 2-d vector fields and trajectories of an RKHS corpus (Figure 3)")
    p.add_argument("dataset", nargs="?", default="rkhs-pretrain", help="an RKHS dataset id (default rkhs-pretrain)")
    p.add_argument("--output", "-o", default="vector-fields.png", help="PNG file to write")
    p.add_argument("--n", type=int, default=4, help="number of panels")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd)
