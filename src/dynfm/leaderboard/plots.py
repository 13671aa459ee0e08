"""Leaderboard figures (matplotlib, Agg, PNG).

* `mse_range_plot` — the paper's Figures 4–5 (left): x is the data fraction, with 0 % for
  zero-shot models; y is the MSE on a log axis; per model a vertical bar from the best to the
  worst run (the robustness measure) with the median marked. Models are offset within a
  fraction so that their bars do not overlap; every model keeps its colour across plots.
* `trajectory_plot` — Figures 4–5 (right): one test window, the true states (context and
  future) against each model's prediction, one panel per state dimension (from the records'
  ``example``, stored for repeat 0 of each run).
* `error_per_step_plot` — median over repeats of the squared error at each horizon step.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dynfm.leaderboard.tables import Entry, pct  # noqa: E402

PALETTE = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"]
FIXED_COLORS = {
    "fm-ft": "#d62728",
    "fm-pre": "#ff7f0e",
    "fm-ft-control": "#9467bd",
    "fm-pre-control": "#bcbd22",
    "lr": "#7f7f7f",
    "fnn": "#1f77b4",
    "st": "#2ca02c",
    "persistence": "#8c564b",
    "parrot": "#e377c2",
    "oracle": "#9e9e9e",
}
LABELS = {
    "fm-ft": "Ft",
    "fm-pre": "Pre",
    "fm-ft-control": "Ft-ctl",
    "fm-pre-control": "Pre-ctl",
    "lr": "LR",
    "fnn": "FNN",
    "st": "ST",
}
DPI = 90


def color(model: str) -> str:
    """A stable colour per model name: the paper's models fixed, others by hash."""
    if model in FIXED_COLORS:
        return FIXED_COLORS[model]
    return PALETTE[int(hashlib.sha1(model.encode()).hexdigest(), 16) % len(PALETTE)]


def label(model: str) -> str:
    return LABELS.get(model, model)


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def mse_range_plot(
    entries: list[Entry], protocol: str, dataset: str, path: str | Path, title: str | None = None
) -> Path:
    """Min–max bar with the median marked, per model and data fraction, log MSE."""
    mine = [e for e in entries if e.protocol == protocol and e.dataset == dataset and e.median is not None]
    if not mine:
        raise ValueError(f"no results with status ok for {dataset} in protocol {protocol}")
    fracs = sorted({e.fraction for e in mine})
    models = sorted({e.model for e in mine}, key=lambda m: (m not in FIXED_COLORS, m))
    per_frac = {f: [m for m in models if any(e.model == m and e.fraction == f for e in mine)] for f in fracs}
    width = 0.8 / max(1, max(len(v) for v in per_frac.values()))
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(fracs), 3.6))
    labelled: set[str] = set()
    for i, f in enumerate(fracs):
        here = per_frac[f]  # offsets among the models present at this fraction: no gaps
        for j, m in enumerate(here):
            e = next(e for e in mine if e.model == m and e.fraction == f)
            x = i + (j - (len(here) - 1) / 2) * width
            ax.vlines(x, e.min, e.max, color=color(m), lw=2.2, alpha=0.85)
            for y in (e.min, e.max):
                ax.plot([x - width * 0.35, x + width * 0.35], [y, y], color=color(m), lw=1)
            ax.plot(
                x, e.median, "o", color=color(m), ms=5, mec="white", mew=0.8, label=None if m in labelled else label(m)
            )
            labelled.add(m)
    ax.set_yscale("log")
    ax.set_xticks(range(len(fracs)), [pct(f) for f in fracs])
    ax.set_xlim(-0.6, len(fracs) - 0.4)
    ax.set_xlabel("data fraction (0 % = zero-shot)")
    ax.set_ylabel("MSE (log)")
    ax.grid(True, axis="y", which="both", alpha=0.25)
    ax.set_title(title or dataset, fontsize=10)
    ax.legend(fontsize=8, frameon=False, loc="center left", bbox_to_anchor=(1.0, 0.5))
    return _save(fig, path)


def headline_examples(records: list[dict[str, Any]], dataset: str, preset: str | None = None) -> dict[str, dict]:
    """Per model, the stored example of repeat 0 at its largest fraction (zero-shot: fraction 0)."""
    best: dict[str, tuple[float, dict]] = {}
    for r in records:
        if r.get("dataset") != dataset or r.get("preset") != preset or r.get("status") != "ok" or not r.get("example"):
            continue
        f = float(r["fraction"])
        if r["model"] not in best or f > best[r["model"]][0]:
            best[r["model"]] = (f, r)
    return {m: r for m, (_, r) in best.items()}


def trajectory_plot(
    records: list[dict[str, Any]],
    dataset: str,
    path: str | Path,
    *,
    preset: str | None = None,
    state_names: list[str] | None = None,
    models: list[str] | None = None,
    title: str | None = None,
) -> Path:
    """Predicted vs true trajectory of the stored example window, one panel per state dimension."""
    ex = headline_examples(records, dataset, preset)
    if models:
        ex = {m: r for m, r in ex.items() if m in models}
    if not ex:
        raise ValueError(
            f"no stored example window for {dataset} (recordings never store one; other datasets: run repeat 0)"
        )
    windows = {r["example"]["window"] for r in ex.values()}
    ref = next(iter(ex.values()))["example"]
    ex = {m: r for m, r in ex.items() if r["example"]["window"] == ref["window"]}
    x_ctx, x_true = np.asarray(ref["x_ctx"]), np.asarray(ref["x_true"])
    c, m_steps, d_x = x_ctx.shape[0], x_true.shape[0], x_true.shape[1]
    names = state_names if state_names and len(state_names) == d_x else [f"x[{i}]" for i in range(d_x)]
    cols = min(d_x, 2)
    rows = int(np.ceil(d_x / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.4 * rows), squeeze=False)
    t_ctx, t_fut = np.arange(c), np.arange(c, c + m_steps)
    for i in range(d_x):
        ax = axes[i // cols][i % cols]
        ax.plot(t_ctx, x_ctx[:, i], color="black", lw=1.2, label="context")
        ax.plot(t_fut, x_true[:, i], color="black", lw=2.0, ls="--", label="true", zorder=5)
        for mname in sorted(ex, key=lambda k: (k not in FIXED_COLORS, k)):
            pred = np.asarray(ex[mname]["example"]["x_pred"])
            f = float(ex[mname]["fraction"])
            ax.plot(t_fut, pred[:, i], color=color(mname), lw=1.2, label=f"{label(mname)} ({pct(f)})")
        ax.axvline(c - 0.5, color="grey", lw=0.6, alpha=0.6)
        ax.set_ylabel(names[i])
        ax.grid(True, alpha=0.25)
    for j in range(d_x, rows * cols):
        axes[j // cols][j % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("step")
    axes[0][0].legend(fontsize=7, frameon=False, loc="best")
    suffix = "" if len(windows) == 1 else " (models differ in window: showing one)"
    fig.suptitle(title or f"{dataset}: test window {ref['window']}{suffix}", fontsize=10)
    return _save(fig, path)


def error_per_step_plot(
    entries: list[Entry], protocol: str, dataset: str, path: str | Path, title: str | None = None
) -> Path:
    """Median squared error per horizon step at each model's largest fraction (zero-shot: 0 %)."""
    mine = [e for e in entries if e.protocol == protocol and e.dataset == dataset and e.per_step_median]
    if not mine:
        raise ValueError(f"no per-step errors for {dataset} in protocol {protocol}")
    head: dict[str, Entry] = {}
    for e in mine:
        if e.model not in head or e.fraction > head[e.model].fraction:
            head[e.model] = e
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for mname in sorted(head, key=lambda k: (k not in FIXED_COLORS, k)):
        e = head[mname]
        steps = np.arange(1, len(e.per_step_median) + 1)
        ax.plot(
            steps,
            np.maximum(e.per_step_median, 1e-300),
            color=color(mname),
            lw=1.4,
            label=f"{label(mname)} ({pct(e.fraction)})",
        )
    ax.set_yscale("log")
    ax.set_xlabel("horizon step")
    ax.set_ylabel("squared error (median over repeats)")
    ax.grid(True, which="both", alpha=0.25)
    ax.set_title(title or f"{dataset}: error per horizon step", fontsize=10)
    ax.legend(fontsize=7, frameon=False, loc="center left", bbox_to_anchor=(1.0, 0.5))
    return _save(fig, path)
