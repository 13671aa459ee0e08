"""Leaderboard figures (matplotlib, Agg, PNG).

* `mse_range_plot` — the paper's Figures 4–5 (left): x is the data fraction, with 0 % for
  zero-shot models; y is the MSE on a log axis; per model a vertical bar from the best to the
  worst run (the robustness measure) with the median marked. Models are offset within a
  fraction so that neither their bars nor their markers overlap. The references (no fit, one
  score) are horizontal lines across every fraction: the level a model must beat.
* `trajectory_plot` — Figures 4–5 (right): one test window, the true states (context and
  future) against each model's prediction, one panel per state dimension (from the records'
  ``example``, stored for repeat 0 of each run).
* `error_per_step_plot` — median over repeats of the squared error at each horizon step.

What a reader can trust in each: the legend names a model exactly as the tables do; a model keeps
one look, distinct from every other model's, in every plot of a board (`dynfm.plots.styles`: its
colour, its family's marker, hollow and dashed for the paper's baselines, lines for the
references); the title names the dataset, the protocol and the repeats; the legend sits outside
the axes, over no data; and the axis limits come from the compared models. A reference far below
all of them (the oracle, which integrates the true simulator: MSE ~1e-14) would stretch a log axis
over ten decades and squeeze every real model into the top one, so it is drawn as a marked floor
instead (`FLOOR`): a line with ▼ at the bottom of the axis, its value in the legend.
"""

from __future__ import annotations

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
from dynfm.plots.styles import EXTRA, FIXED_COLORS, FLOOR, Style, color, floors, palette, style  # noqa: E402, F401
from dynfm.plots.styles import order as _style_order  # noqa: E402

DPI = 100
FONT = 8.5  # legend and tick labels: about 12 px at DPI, the page's small print


def label(model: str) -> str:
    """The legend name of a model: its name in the tables."""
    return model


def _order(models: Iterable[str]) -> list[str]:
    """Legend order: the built-ins by family (`dynfm.plots.styles.STYLES`), then the others by name."""
    return _style_order(models)


def _repeats(entries: list[Entry]) -> int:
    """Repeats per trained model: the most ok runs of any trained entry (zero-shot entries: 1 run)."""
    return max((e.n for e in entries if e.fraction > 0), default=max((e.n for e in entries), default=0))


def _subtitle(protocol: str, repeats: int, what: str, trained: bool = True) -> str:
    if not trained:  # a test-only column: no model trains on it
        return f"protocol {protocol}, zero-shot and references only (one run each){what}"
    return f"protocol {protocol}, {repeats} repeat{'s' if repeats != 1 else ''} per trained model{what}"


def _legend(ax: Any, handles: list[Any] | None = None) -> None:
    """Outside the axes, on the right: it never covers data."""
    kw: dict[str, Any] = {"fontsize": FONT, "frameon": False, "loc": "center left", "bbox_to_anchor": (1.01, 0.5)}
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


def _handle(st: Style, text: str) -> Line2D:
    """A legend entry in a model's look: its marker (hollow or filled) on its line style."""
    if st.reference:
        return Line2D([], [], color=st.color, ls=st.ls, lw=1.6, label=text)
    return Line2D([], [], color=st.color, ls=st.ls, lw=1.2, marker=st.marker, ms=6,
                  mfc=st.color if st.filled else "white", mec=st.color, mew=1.2, label=text)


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
    """Min–max bar with the median marked, per model and data fraction, log MSE; references as lines."""
    mine = [e for e in entries if e.protocol == protocol and e.dataset == dataset and e.median is not None]
    if not mine:
        raise ValueError(f"no results with status ok for {dataset} in protocol {protocol}")
    col = colors or palette(e.model for e in mine)
    kinds = {e.model: e.kind for e in mine}
    span = {m: (min(e.min for e in mine if e.model == m), max(e.max for e in mine if e.model == m)) for m in kinds}
    floor = floors(span, kinds)
    looks = {m: style(m, col, reference=kinds[m] == "reference") for m in kinds}
    points = [e for e in mine if not looks[e.model].reference]
    fracs = sorted({e.fraction for e in points}) or [0.0]
    models = _order({e.model for e in points})
    per_frac = {f: [m for m in models if any(e.model == m and e.fraction == f for e in points)] for f in fracs}
    width = 0.8 / max(1, max(len(v) for v in per_frac.values()))
    fig, ax = plt.subplots(figsize=(2.0 + 1.5 * len(fracs), 4.0))
    shown = [e for e in mine if e.model not in floor]
    lo, hi = min(e.min for e in shown), max(e.max for e in shown)
    hi = max(hi, lo * 10)  # at least a decade, so that a single flat score still gets an axis
    bottom, top = lo / 3.0, hi * 3.0
    left, right = -0.6, len(fracs) - 0.4
    handles: dict[str, Any] = {}
    for i, f in enumerate(fracs):
        here = per_frac[f]  # offsets among the models present at this fraction: no gaps
        for j, m in enumerate(here):
            e = next(e for e in points if e.model == m and e.fraction == f)
            st = looks[m]
            x = i + (j - (len(here) - 1) / 2) * width
            if e.max > e.min:  # one run (or runs that agree): the marker alone, no bar through it
                ax.vlines(x, e.min, e.max, color=st.color, lw=2.2 if st.filled else 1.6, alpha=0.9,
                          linestyles=[st.ls])
                ax.hlines([e.min, e.max], x - width * 0.3, x + width * 0.3, color=st.color, lw=1.2)
            ax.plot(x, e.median, zorder=4, **st.marker_kw(7.5))
            handles.setdefault(m, _handle(st, label(m)))
    for m in _order(m for m in kinds if looks[m].reference):  # the level a model must beat, across fractions
        st, e = looks[m], min((e for e in mine if e.model == m), key=lambda e: e.fraction)
        if m in floor:  # far below the others: a line on the floor of the axis, its value in the legend
            y = bottom * 1.35
            handles[m] = ax.plot([left + 0.05, right - 0.05], [y, y], color=st.color, ls=st.ls, lw=1.2,
                                 marker="v", ms=7, mfc=st.color, mec="black", mew=0.6, markevery=[0, 1],
                                 label=f"{label(m)} ({fmt(e.median)}, below the axis)")[0]
            continue
        ax.axhline(e.median, color=st.color, ls=st.ls, lw=1.6, zorder=2)
        handles[m] = _handle(st, f"{label(m)} ({fmt(e.median)})")
    ax.set_yscale("log")
    ax.set_ylim(bottom, top)
    ax.set_xticks(range(len(fracs)), [pct(f) for f in fracs], fontsize=FONT + 0.5)
    ax.tick_params(axis="y", labelsize=FONT)
    ax.set_xlim(left, right)
    ax.set_xlabel("data fraction (0 % = zero-shot)", fontsize=FONT + 0.5)
    ax.set_ylabel("MSE (log)", fontsize=FONT + 0.5)
    ax.grid(True, axis="y", which="both", alpha=0.25)
    k = repeats if repeats is not None else _repeats(mine)
    refs = ", references as lines" if any(looks[m].reference for m in kinds) else ""
    trained = any(e.fraction > 0 for e in mine)
    ax.set_title(title or f"{dataset}: MSE, best to worst run, median marked{refs}\n"
                 f"{_subtitle(protocol, k, '', trained)}",
                 fontsize=FONT + 0.5)
    _legend(ax, [handles[m] for m in [*models, *_order(m for m in kinds if looks[m].reference)] if m in handles])
    return _save(fig, path)


def j_mark(model: str, models: Iterable[str]) -> int:
    """Where a model's line starts its markers (``markevery=(start, every)``): staggered by the model's
    place in the legend, so that lines that run together do not stack their markers on one step."""
    return _order(models).index(model) % 4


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
            ax.plot(t_fut, pred[:, i], **style(mname, col).line_kw(1.2), markevery=(j_mark(mname, ex), 8),
                    label=f"{label(mname)} ({pct(f)})")
        ax.axvline(c - 0.5, color="grey", lw=0.6, alpha=0.6)
        ax.set_ylabel(names[i])
        ax.grid(True, alpha=0.25)
    for j in range(d_x, rows * cols):
        axes[j // cols][j % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("step")
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=FONT, frameon=False, loc="center left", bbox_to_anchor=(1.0, 0.5))
    suffix = "" if len(windows) == 1 else " (models differ in window: showing one)"
    proto = f"protocol {protocol}, " if protocol else ""
    fig.suptitle(
        title or f"{dataset}: test window {ref['window']}{suffix}\n{proto}repeat 0 of each model at its largest "
        "fraction (0 % = zero-shot)",
        fontsize=FONT + 0.5,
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
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    handles = []
    for mname in _order(head):
        e = head[mname]
        if mname in floor:
            handles.append(Line2D([], [], color=style(mname, col).color, marker="v", ls="none", mec="black", mew=0.6,
                                  label=f"{label(mname)} ({pct(e.fraction)}; ≤ {fmt(span[mname][1])}, below the axis)"))
            continue
        steps = np.arange(1, len(e.per_step_median) + 1)
        handles += ax.plot(
            steps,
            np.maximum(e.per_step_median, 1e-300),
            **style(mname, col, reference=e.kind == "reference").line_kw(1.4),
            markevery=(j_mark(mname, head), 6),
            label=f"{label(mname)} ({pct(e.fraction)})",
        )
    ax.set_yscale("log")
    shown = [v for m, v in span.items() if m not in floor]
    lo, hi = max(min(v[0] for v in shown), 1e-300), max(v[1] for v in shown)
    ax.set_ylim(lo / 3.0, max(hi, lo * 10) * 3.0)
    for h in handles:
        if h.get_label().split(" ")[0] in floor:  # the floor's marker at the bottom of the axis
            ax.plot(1, lo / 3.0 * 1.35, "v", color=h.get_color(), ms=7, mec="black", mew=0.6, clip_on=False)
    ax.set_xlabel("horizon step")
    ax.set_ylabel("squared error (median over repeats)")
    ax.grid(True, which="both", alpha=0.25)
    k = repeats if repeats is not None else _repeats(mine)
    ax.set_title(
        title or f"{dataset}: error per horizon step\n"
        f"{_subtitle(protocol, k, ', each at its largest fraction', any(e.fraction > 0 for e in mine))}",
        fontsize=FONT + 0.5,
    )
    _legend(ax, handles)
    return _save(fig, path)
