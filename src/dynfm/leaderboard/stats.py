"""fev-style statistics per protocol: pairwise win rate and skill score, with bootstrap intervals.

Mean rank says who is ahead, not by how much nor how surely. fev-bench (autogluon/fev,
``fev.analysis.leaderboard``) ranks forecasting models by two numbers, computed here over the
(dataset, fraction) cells of a protocol — the same columns the mean rank uses (a zero-shot model
competes in every column of its dataset), among ranked models only (no ``reference``, no leak):

* **win rate**: over every cell and every other model present in it, the share of pairwise
  comparisons a model wins on the cell's score, ties counting half;
* **skill score**: ``1 − geometric mean`` over cells of the MSE ratio to a named baseline
  (``lr``), each ratio clipped to ``[1e-3, 5]`` as fev clips its relative errors
  (``min_relative_error``, ``max_relative_error``), so one catastrophic cell cannot dominate.
  > 0 beats the baseline, 1 is perfect; cells without the baseline are skipped.

A cell's score is the median MSE over the repeats, as in the tables. The 95 % intervals are a
percentile bootstrap with a fixed seed (`SEED`, `N_BOOT` resamples): each replicate redraws,
with replacement, the repeats of every (model, cell) and recomputes both statistics. The results
records hold one MSE per run (already averaged over the test windows), not per-window errors, so
test windows cannot be resampled: the intervals cover the spread over training repeats (seeds
and training subsets) only, and a deterministic model (zero-shot, or lr at 100 %) contributes a
fixed score. The table note says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from dynfm.leaderboard.tables import LR, dataset_key

SEED = 0
N_BOOT = 1000
CLIP = (1e-3, 5.0)  # fev.analysis.leaderboard: min_relative_error, max_relative_error
NOTE = (
    f"Win rate: share of pairwise (cell, opponent) comparisons won on the median MSE, ties half. "
    f"Skill: 1 − geometric mean over cells of median MSE / median MSE of `{LR}`, each ratio clipped to "
    f"[{CLIP[0]:g}, {CLIP[1]:g}] as fev does. Cells are the (dataset, fraction) columns of the ranking. "
    f"[95 % interval]: percentile bootstrap, {N_BOOT} resamples (seed {SEED}) of the repeats of every "
    "(model, cell); the records hold one MSE per run, not per test window, so windows are not resampled "
    "and a deterministic model (zero-shot, lr at 100 %) has a fixed score."
)


@dataclass
class ModelStats:
    """The fev-style statistics of one model in one protocol."""

    protocol: str
    model: str
    win_rate: float | None
    win_lo: float | None
    win_hi: float | None
    skill: float | None
    skill_lo: float | None
    skill_hi: float | None
    n_cells: int
    n_skill_cells: int


def _cells(records: list[dict[str, Any]]) -> list[tuple[str, float]]:
    """The (dataset, fraction) columns of the ranking: trained fractions, or 0 % for a test-only dataset."""
    fr: dict[str, set[float]] = {}
    for r in records:
        fr.setdefault(dataset_key(r), set()).add(float(r["fraction"]))
    cols: list[tuple[str, float]] = []
    for ds in sorted(fr):
        trained = sorted(f for f in fr[ds] if f > 0)
        cols += [(ds, f) for f in (trained or [0.0])]
    return cols


def compute(
    records: list[dict[str, Any]],
    kinds: dict[str, tuple[str, bool]],
    *,
    baseline: str = LR,
    n_boot: int = N_BOOT,
    seed: int = SEED,
) -> list[ModelStats]:
    """Win rate and skill score per model of each protocol in ``records`` (valid records only).

    ``kinds`` maps a model to (kind, trained_on_eval_data); references and leaking models are not
    ranked and get no statistics."""
    out: list[ModelStats] = []
    rng = np.random.default_rng(seed)
    for proto in sorted({r["protocol"] for r in records}):
        recs = [
            r
            for r in records
            if r["protocol"] == proto
            and r["status"] == "ok"
            and kinds.get(r["model"], ("from-scratch", False))[0] != "reference"
            and not kinds.get(r["model"], ("from-scratch", False))[1]
        ]
        if not recs:
            continue
        cols = _cells(recs)
        models = sorted({r["model"] for r in recs})
        runs: dict[tuple[str, str, float], list[float]] = {}
        for r in recs:
            runs.setdefault((r["model"], dataset_key(r), float(r["fraction"])), []).append(float(r["mse"]))
        M, C = len(models), len(cols)
        point = np.full((M, C), np.nan)
        boot = np.full((n_boot, M, C), np.nan)
        for mi, m in enumerate(models):
            for ci, (ds, f) in enumerate(cols):
                v = runs.get((m, ds, f)) or (runs.get((m, ds, 0.0)) if f > 0 else None)
                if not v:
                    continue
                a = np.asarray(v)
                point[mi, ci] = np.median(a)
                boot[:, mi, ci] = np.median(a[rng.integers(0, len(a), size=(n_boot, len(a)))], axis=1)
        win_p, win_b = _win_rate(point[None])[0], _win_rate(boot)
        bi = models.index(baseline) if baseline in models else None
        sk_p = _skill(point[None], bi)[0] if bi is not None else np.full(M, np.nan)
        sk_b = _skill(boot, bi) if bi is not None else np.full((n_boot, M), np.nan)
        n_sk = (
            np.sum(np.isfinite(point) & np.isfinite(point[bi])[None], axis=1) if bi is not None else np.zeros(M, int)
        )
        for mi, m in enumerate(models):
            out.append(
                ModelStats(
                    protocol=proto,
                    model=m,
                    win_rate=_f(win_p[mi]),
                    win_lo=_q(win_b[:, mi], 2.5),
                    win_hi=_q(win_b[:, mi], 97.5),
                    skill=_f(sk_p[mi]),
                    skill_lo=_q(sk_b[:, mi], 2.5),
                    skill_hi=_q(sk_b[:, mi], 97.5),
                    n_cells=int(np.sum(np.isfinite(point[mi]))),
                    n_skill_cells=int(n_sk[mi]),
                )
            )
    return out


def _win_rate(s: np.ndarray) -> np.ndarray:
    """[B, M, C] scores (NaN: absent) → [B, M] share of (cell, opponent) comparisons won, ties half."""
    a, b = s[:, :, None, :], s[:, None, :, :]
    both = np.isfinite(a) & np.isfinite(b)
    m = s.shape[1]
    both &= ~np.eye(m, dtype=bool)[None, :, :, None]
    with np.errstate(invalid="ignore"):
        score = np.where(a < b, 1.0, np.where(a == b, 0.5, 0.0))
    won = np.sum(np.where(both, score, 0.0), axis=(2, 3))
    n = np.sum(both, axis=(2, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, won / np.maximum(n, 1), np.nan)


def _skill(s: np.ndarray, bi: int) -> np.ndarray:
    """[B, M, C] scores → [B, M] 1 − geometric mean of clipped ratios to model ``bi``."""
    base = s[:, bi : bi + 1, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.clip(s / base, *CLIP)
        logs = np.log(ratio)
    ok = np.isfinite(logs)
    n = ok.sum(axis=2)
    mean = np.where(ok, logs, 0.0).sum(axis=2) / np.maximum(n, 1)
    return np.where(n > 0, 1.0 - np.exp(mean), np.nan)


CSV_COLUMNS = ("win_rate", "win_rate_lo", "win_rate_hi", "skill_score", "skill_score_lo", "skill_score_hi")


def csv_fields(m: ModelStats) -> dict[str, float | None]:
    """The statistics as leaderboard.csv columns (the same for every row of the model in the protocol)."""
    vals = (m.win_rate, m.win_lo, m.win_hi, m.skill, m.skill_lo, m.skill_hi)
    return {k: (None if v is None else round(v, 6)) for k, v in zip(CSV_COLUMNS, vals, strict=True)}


def _f(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _q(v: np.ndarray, q: float) -> float | None:
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if v.size else None


def interval(v: float | None, lo: float | None, hi: float | None, digits: int = 2) -> str:
    """``0.62 [0.55, 0.70]``, or ``–``."""
    if v is None:
        return "–"
    if lo is None or hi is None:
        return f"{v:.{digits}f}"
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
