"""Trajectory plots: a few windows of a dataset, one panel per state dimension and one for the action.

``dynfm plot trajectory ID`` draws the picture on each dataset card, so a reader sees the data
itself (its scale, smoothness, noise, how the action looks) before any number. The windows are
picked with a fixed seed so a card's figure is reproducible; the benchmark split point ``c`` is
marked because that is where a model's prediction starts.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from dynfm.data.api import load_dataset


def plot_trajectories(
    ts: Any,
    *,
    n: int = 4,
    seed: int = 0,
    indices: list[int] | None = None,
    context: int | None = 32,
    title: str | None = None,
    out: Path | str | None = None,
    dpi: int = 90,
):
    """Plot ``n`` trajectories of a `TrajectorySet` (or anything with ``x``, ``u``, ``dt``).

    Returns the matplotlib figure; writes it to ``out`` when given (PNG by suffix).
    """
    import matplotlib  # heavy; and the backend must be chosen before pyplot is imported

    if out is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(ts.x)
    u = np.asarray(ts.u)
    dt = np.asarray(ts.dt, dtype=np.float64).reshape(-1)
    if x.ndim != 3 or len(x) == 0:
        raise ValueError(f"plot_trajectories: need x [N, L, d_x] with N > 0, got shape {x.shape}")
    if indices is None:
        rng = np.random.default_rng(seed)
        indices = sorted(rng.choice(len(x), size=min(n, len(x)), replace=False).tolist())
    meta = getattr(ts, "meta", {}) or {}
    schema = meta.get("schema") or {}
    names = list(schema.get("state_names") or [f"x{i + 1}" for i in range(x.shape[2])])
    units = list(schema.get("state_units") or [""] * x.shape[2])
    anames = list(schema.get("action_names") or ["u"])
    aunits = list(schema.get("action_units") or [""])
    d = x.shape[2] + 1
    fig, axes = plt.subplots(d, 1, figsize=(6.4, 1.25 * d + 0.6), sharex=True, constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j, i in enumerate(indices):
        t = np.arange(x.shape[1]) * (dt[i] if dt.size > 1 else float(dt[0]))
        c = colors[j % len(colors)]
        for k in range(x.shape[2]):
            axes[k].plot(t, x[i, :, k], color=c, lw=1.2)
        axes[-1].step(t, u[i, :, 0], where="post", color=c, lw=1.0)
    for k in range(x.shape[2]):
        axes[k].set_ylabel(f"{names[k]}\n[{units[k]}]" if units[k] else names[k], fontsize=8)
    axes[-1].set_ylabel(f"{anames[0]}\n[{aunits[0]}]" if aunits[0] else anames[0], fontsize=8)
    axes[-1].set_xlabel("time in window [s]")
    if context is not None and context < x.shape[1]:
        tc = context * float(np.median(dt))
        for ax in axes:
            ax.axvline(tc, color="0.6", lw=0.8, ls="--")
        axes[0].annotate("context | prediction", (tc, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                         ha="center", va="bottom", color="0.4")
    for ax in axes:
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(title or meta.get("dataset") or "trajectories", fontsize=9)
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi)
        plt.close(fig)
    return fig


def cmd_trajectory(args: argparse.Namespace) -> int:
    ts = load_dataset(args.dataset, split=args.split, preset=args.preset, progress=not args.quiet)
    out = Path(args.output or f"{args.dataset.split('@')[0]}-{args.split}-trajectories.png")
    title = args.title or f"{ts.dataset} · {args.split} · {min(args.n, len(ts))} of {len(ts)} windows"
    plot_trajectories(ts, n=args.n, seed=args.seed, context=args.context, title=title, out=out, dpi=args.dpi)
    print(f"wrote {out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``trajectory`` to ``dynfm plot``."""
    text = "plot a few trajectories of a dataset (one panel per state and the action)"
    p = sub.add_parser("trajectory", help=text, description=text)
    p.add_argument("dataset", metavar="ID", help="dataset id, NAME or NAME@vN")
    p.add_argument("--split", default="test", help="split to draw from (default test)")
    p.add_argument("--preset", default=None, help="a preset of the dataset (e.g. small)")
    p.add_argument("--n", type=int, default=4, help="number of trajectories (default 4)")
    p.add_argument("--seed", type=int, default=0, help="which trajectories (fixed seed, default 0)")
    p.add_argument("--context", type=int, default=32, help="mark the context length c (default 32)")
    p.add_argument("--title", default=None, help="figure title")
    p.add_argument("--dpi", type=int, default=90, help="resolution (default 90: small card figures)")
    p.add_argument("-o", "--output", default=None, help="output PNG (default: <id>-<split>-trajectories.png)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_trajectory)
