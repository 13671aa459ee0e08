"""Leaderboard figures (matplotlib, Agg, PNG).

* `mse_range_plot` — the paper's Figures 4–5 (left): x is the data fraction, with 0 % for
  zero-shot models; y is the MSE on a log axis; per model a vertical bar from the best to the
  worst run (the robustness measure) with the median marked. Models are offset within a
  fraction so that their bars do not overlap.
* `trajectory_plot` — Figures 4–5 (right): one test window, the true states (context and
  future) against each model's prediction, one panel per state dimension (from the records'
  ``example``, stored for repeat 0 of each run).
* `error_per_step_plot` — median over repeats of the squared error at each horizon step.

What a reader can trust in each: the legend names a model exactly as the tables do; a model keeps
one colour, distinct from every other model's, in every plot of a board (`palette`); the title
names the dataset, the protocol and the repeats; the legend sits outside the axes, over no data;
and the axis limits come from the compared models. A reference far below all of them (the oracle,
which integrates the true simulator: MSE ~1e-14) would stretch a log axis over ten decades and
squeeze every real model into the top one, so it is drawn as a marked floor instead (`FLOOR`): a
▼ at the bottom of the axis, its value in the legend.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from dynfm.fileio import atomic_path  # noqa: E402
from dynfm.leaderboard.tables import Entry, fmt, pct  # noqa: E402

# One colour per built-in, all distinct: a family shares a hue (fine-tuned reds, zero-shot oranges,
# the paper's baselines blues and cyans, references browns and greys), the variant a lighter shade.
# The first recipe's fm-ft-r1 / fm-pre-r1 keep the colours they had as fm-ft / fm-pre; the second
# recipe's take darker shades of the same hues.
FIXED_COLORS = {
    "fm-ft": "#8b0000",
    "fm-ft-r1": "#d62728",
    "fm-ft-control": "#9467bd",
    "fm-ft-mech": "#ff9896",
    "fm-pre": "#a05000",
    "fm-pre-r1": "#ff7f0e",
    "fm-pre-control": "#bcbd22",
    "fm-pre-mech": "#ffbb78",
    "fm-pre-mech-bounded": "#d99a3e",  # fm-pre-mech's hue, darker
    "fnn": "#1f77b4",
    "fnn-paper": "#aec7e8",
    "lr": "#17becf",
    "lr-paper": "#9edae5",
    "st": "#17651a",
    "st-r1": "#2ca02c",
    "persistence": "#8c564b",
    "parrot": "#e377c2",
    "oracle": "#7f7f7f",
    "context-lr": "#c5b0d5",
}
# Models of one's own: colours no built-in uses, handed out in name order by `palette`.
EXTRA = ["#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#31a354", "#e6550d", "#756bb1",
         "#636363", "#98df8a", "#c49c94", "#f7b6d2", "#dbdb8d"]
FLOOR = 1e-3  # a reference whose worst score is below FLOOR × every other model's best is drawn as a floor
DPI = 90


def color(model: str) -> str:
    """A built-in's fixed colour; any other model's by hash among `EXTRA` (see `palette` for a board)."""
    if model in FIXED_COLORS:
        return FIXED_COLORS[model]
    return EXTRA[int(hashlib.sha1(model.encode()).hexdigest(), 16) % len(EXTRA)]


def palette(models: Iterable[str]) -> dict[str, str]:
    """Colours of every model of a board: built-ins fixed, the others from `EXTRA` in name order.

    Built once per board and passed to every plot, so that two models of one's own never share a
    colour (a hash could collide) and each keeps its colour across plots."""
    out = {m: FIXED_COLORS[m] for m in models if m in FIXED_COLORS}
    others = sorted(set(models) - set(out))
    for i, m in enumerate(others):
        out[m] = EXTRA[i] if i < len(EXTRA) else color(m)
    return out


def label(model: str) -> str:
    """The legend name of a model: its name in the tables."""
    return model


def _order(models: Iterable[str]) -> list[str]:
    """Legend order: the built-ins by family (as in `FIXED_COLORS`), then the others by name."""
    known = list(FIXED_COLORS)
    return sorted(models, key=lambda m: (m not in FIXED_COLORS, known.index(m) if m in FIXED_COLORS else 0, m))


def _repeats(entries: list[Entry]) -> int:
    """Repeats per trained model: the most ok runs of any trained entry (zero-shot entries: 1 run)."""
    return max((e.n for e in entries if e.fraction > 0), default=max((e.n for e in entries), default=0))


def _subtitle(protocol: str, repeats: int, what: str) -> str:
    return f"protocol {protocol}, {repeats} repeat{'s' if repeats != 1 else ''} per trained model{what}"


def floors(scores: Mapping[str, tuple[float, float]], kinds: Mapping[str, str]) -> set[str]:
    """The references drawn as a floor: (best, worst) of each far below every other model's best."""
    refs = {m for m in scores if kinds.get(m) == "reference"}
    for m in sorted(refs, key=lambda m: scores[m][1]):
        rest = [lo for k, (lo, _) in scores.items() if k != m and k not in refs]
        if not rest or scores[m][1] >= FLOOR * min(rest):
            refs.discard(m)
    return refs


def _legend(ax: Any, handles: list[Any] | None = None) -> None:
    """Outside the axes, on the right: it never covers data."""
    kw: dict[str, Any] = {"fontsize": 8, "frameon": False, "loc": "center left", "bbox_to_anchor": (1.01, 0.5)}
    if handles is not None:
        kw["handles"] = handles
    ax.legend(**kw)


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, bbox_inches="tight")  # the temp name ends in .tmp
    plt.close(fig)
    return path


def mse_range_plot(
    entries: list[Entry],
    protocol: str,
    dataset: str,
    path: str | Path,
    title: str | None = None,
    *,
    colors: Mapping[str, str] | None = None,
    repeats: int | None = None,
) -> Path:
    """Min–max bar with the median marked, per model and data fraction, log MSE."""
    mine = [e for e in entries if e.protocol == protocol and e.dataset == dataset and e.median is not None]
    if not mine:
        raise ValueError(f"no results with status ok for {dataset} in protocol {protocol}")
    col = colors or palette(e.model for e in mine)
    kinds = {e.model: e.kind for e in mine}
    span = {m: (min(e.min for e in mine if e.model == m), max(e.max for e in mine if e.model == m)) for m in kinds}
    floor = floors(span, kinds)
    fracs = sorted({e.fraction for e in mine})
    models = _order(kinds)
    per_frac = {f: [m for m in models if any(e.model == m and e.fraction == f for e in mine)] for f in fracs}
    width = 0.8 / max(1, max(len(v) for v in per_frac.values()))
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(fracs), 3.6))
    shown = [e for e in mine if e.model not in floor]
    lo, hi = min(e.min for e in shown), max(e.max for e in shown)
    hi = max(hi, lo * 10)  # at least a decade, so that a single flat score still gets an axis
    bottom, top = lo / 3.0, hi * 3.0
    handles: dict[str, Any] = {}
    for i, f in enumerate(fracs):
        here = per_frac[f]  # offsets among the models present at this fraction: no gaps
        for j, m in enumerate(here):
            e = next(e for e in mine if e.model == m and e.fraction == f)
            x = i + (j - (len(here) - 1) / 2) * width
            if m in floor:  # far below the others: a marker on the floor of the axis, its value in the legend
                handles[m] = ax.plot(
                    x, bottom * 1.35, "v", color=col[m], ms=7, mec="black", mew=0.6,
                    label=f"{label(m)} ({fmt(e.median)}, below the axis)",
                )[0]
                continue
            ax.vlines(x, e.min, e.max, color=col[m], lw=2.2, alpha=0.85)
            for y in (e.min, e.max):
                ax.plot([x - width * 0.35, x + width * 0.35], [y, y], color=col[m], lw=1)
            h = ax.plot(x, e.median, "o", color=col[m], ms=5, mec="white", mew=0.8, label=label(m))[0]
            handles.setdefault(m, h)
    ax.set_yscale("log")
    ax.set_ylim(bottom, top)
    ax.set_xticks(range(len(fracs)), [pct(f) for f in fracs])
    ax.set_xlim(-0.6, len(fracs) - 0.4)
    ax.set_xlabel("data fraction (0 % = zero-shot)")
    ax.set_ylabel("MSE (log)")
    ax.grid(True, axis="y", which="both", alpha=0.25)
    k = repeats if repeats is not None else _repeats(mine)
    ax.set_title(title or f"{dataset}: MSE, best to worst run, median marked\n{_subtitle(protocol, k, '')}",
                 fontsize=9)
    _legend(ax, [handles[m] for m in models if m in handles])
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
    colors: Mapping[str, str] | None = None,
    protocol: str | None = None,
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
    col = colors or palette(ex)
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
        for mname in _order(ex):
            pred = np.asarray(ex[mname]["example"]["x_pred"])
            f = float(ex[mname]["fraction"])
            ax.plot(t_fut, pred[:, i], color=col[mname], lw=1.2, label=f"{label(mname)} ({pct(f)})")
        ax.axvline(c - 0.5, color="grey", lw=0.6, alpha=0.6)
        ax.set_ylabel(names[i])
        ax.grid(True, alpha=0.25)
    for j in range(d_x, rows * cols):
        axes[j // cols][j % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("step")
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, frameon=False, loc="center left", bbox_to_anchor=(1.0, 0.5))
    suffix = "" if len(windows) == 1 else " (models differ in window: showing one)"
    proto = f"protocol {protocol}, " if protocol else ""
    fig.suptitle(
        title or f"{dataset}: test window {ref['window']}{suffix}\n{proto}repeat 0 of each model at its largest "
        "fraction (0 % = zero-shot)",
        fontsize=9,
    )
    return _save(fig, path)


def error_per_step_plot(
    entries: list[Entry],
    protocol: str,
    dataset: str,
    path: str | Path,
    title: str | None = None,
    *,
    colors: Mapping[str, str] | None = None,
    repeats: int | None = None,
) -> Path:
    """Median squared error per horizon step at each model's largest fraction (zero-shot: 0 %)."""
    mine = [e for e in entries if e.protocol == protocol and e.dataset == dataset and e.per_step_median]
    if not mine:
        raise ValueError(f"no per-step errors for {dataset} in protocol {protocol}")
    head: dict[str, Entry] = {}
    for e in mine:
        if e.model not in head or e.fraction > head[e.model].fraction:
            head[e.model] = e
    col = colors or palette(head)
    span = {m: (min(e.per_step_median), max(e.per_step_median)) for m, e in head.items()}
    floor = floors(span, {m: e.kind for m, e in head.items()})
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    handles = []
    for mname in _order(head):
        e = head[mname]
        if mname in floor:
            handles.append(Line2D([], [], color=col[mname], marker="v", ls="none", mec="black", mew=0.6,
                                  label=f"{label(mname)} ({pct(e.fraction)}; ≤ {fmt(span[mname][1])}, below the axis)"))
            continue
        steps = np.arange(1, len(e.per_step_median) + 1)
        handles += ax.plot(
            steps,
            np.maximum(e.per_step_median, 1e-300),
            color=col[mname],
            lw=1.4,
            label=f"{label(mname)} ({pct(e.fraction)})",
        )
    ax.set_yscale("log")
    shown = [v for m, v in span.items() if m not in floor]
    lo, hi = max(min(v[0] for v in shown), 1e-300), max(v[1] for v in shown)
    ax.set_ylim(lo / 3.0, max(hi, lo * 10) * 3.0)
    if floor:
        for h in handles:
            if h.get_marker() == "v":
                ax.plot(1, lo / 3.0 * 1.35, "v", color=h.get_color(), ms=7, mec="black", mew=0.6, clip_on=False)
    ax.set_xlabel("horizon step")
    ax.set_ylabel("squared error (median over repeats)")
    ax.grid(True, which="both", alpha=0.25)
    k = repeats if repeats is not None else _repeats(mine)
    ax.set_title(
        title or f"{dataset}: error per horizon step\n{_subtitle(protocol, k, ', each at its largest fraction')}",
        fontsize=9,
    )
    _legend(ax, handles)
    return _save(fig, path)
