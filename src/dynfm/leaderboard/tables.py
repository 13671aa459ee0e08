"""Leaderboard tables: per dataset models × fractions, and an overall ranking.

For each (protocol, dataset, model, fraction) the runs of all repeats are summarized by the
median MSE (the headline: robust to one bad seed), the ``[min, max]`` range over repeats (the
paper's robustness measure), the IQR, mean ± std, the skill relative to ``lr`` and a rank.

Conventions, chosen so that zero-shot models compete fairly with trained ones:

* a zero-shot model has one entry at fraction 0 (it needs no training data);
* **rank** within a dataset is per fraction column, by median MSE, among ranked submissions
  (``reference`` models are shown but never ranked); a zero-shot entry competes in every
  column — it would be available at any data budget — and its row shows its rank in the
  smallest-data column;
* **skill** = 1 − median / median(lr) at the same fraction (zero-shot: lr at the smallest
  fraction); > 0 is better than linear regression, 1 is perfect;
* the **overall ranking** is the mean of a model's ranks over every (dataset, fraction) column
  it appears in, ties broken by the geometric mean of median MSE ratios to lr.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

LR = "lr"


@dataclass
class Entry:
    """Summary over repeats of one model at one fraction of one dataset."""

    protocol: str
    dataset: str  # id@vN, with +preset when built from a preset
    model: str
    kind: str
    fraction: float
    n: int  # runs with status ok
    n_na: int  # runs not applicable
    median: float | None = None
    min: float | None = None
    max: float | None = None
    q1: float | None = None
    q3: float | None = None
    mean: float | None = None
    std: float | None = None
    nmse_median: float | None = None
    skill: float | None = None
    rank: int | None = None
    per_step_median: list[float] = field(default_factory=list)
    leak: bool = False

    @property
    def ranked(self) -> bool:
        return self.kind != "reference" and not self.leak and self.median is not None

    @property
    def zero_shot(self) -> bool:
        return self.fraction == 0.0

    def range_text(self) -> str:
        return "n/a" if self.median is None else f"{fmt(self.median)} [{fmt(self.min)}, {fmt(self.max)}]"


def fmt(v: float | None) -> str:
    """Numbers spanning decades (MSEs) printed with three significant digits."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.3g}"


def pct(f: float) -> str:
    return f"{f * 100:g} %"


def dataset_key(rec: dict[str, Any]) -> str:
    return rec["dataset"] + (f"+{rec['preset']}" if rec.get("preset") else "")


def aggregate(submissions: Iterable[tuple[Any, list[dict[str, Any]]]]) -> list[Entry]:
    """``[(Submission, records)]`` → one `Entry` per (protocol, dataset, model, fraction), ranked."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    kinds: dict[str, tuple[str, bool]] = {}
    for sub, recs in submissions:
        kinds[sub.name] = (sub.kind, bool(sub.trained_on_eval_data))
        for r in recs:
            key = (r["protocol"], dataset_key(r), r["model"], float(r["fraction"]))
            groups.setdefault(key, []).append(r)
    entries = []
    for (proto, ds, model, frac), recs in sorted(groups.items()):
        kind, leak = kinds.get(model, ("from-scratch", False))
        ok = [r for r in recs if r["status"] == "ok"]
        e = Entry(
            protocol=proto,
            dataset=ds,
            model=model,
            kind=kind,
            fraction=frac,
            n=len(ok),
            n_na=sum(r["status"] == "not_applicable" for r in recs),
            leak=leak,
        )
        if ok:
            mse = np.array([r["mse"] for r in ok], dtype=np.float64)
            e.median, e.min, e.max = float(np.median(mse)), float(mse.min()), float(mse.max())
            e.q1, e.q3 = (float(v) for v in np.percentile(mse, [25, 75]))
            e.mean, e.std = float(mse.mean()), float(mse.std(ddof=1)) if len(mse) > 1 else 0.0
            e.nmse_median = float(np.median([r["nmse"] for r in ok]))
            steps = [r["mse_per_step"] for r in ok if r.get("mse_per_step")]
            if steps and len({len(s) for s in steps}) == 1:
                e.per_step_median = [float(v) for v in np.median(np.asarray(steps, dtype=np.float64), axis=0)]
        entries.append(e)
    _skill_and_rank(entries)
    return entries


def trained_fractions(entries: list[Entry], protocol: str, dataset: str) -> list[float]:
    return sorted({e.fraction for e in entries if e.protocol == protocol and e.dataset == dataset and e.fraction > 0})


def column(entries: list[Entry], protocol: str, dataset: str, frac: float) -> list[Entry]:
    """The entries competing at one data fraction: trained at ``frac`` plus every zero-shot entry."""
    return [
        e
        for e in entries
        if e.protocol == protocol and e.dataset == dataset and (e.fraction == frac or e.fraction == 0.0)
    ]


def _ranks(col: list[Entry]) -> dict[int, int]:
    """Competition ranks ("1224") by median MSE among ranked entries; keyed by id(entry)."""
    ranked = sorted((e for e in col if e.ranked), key=lambda e: e.median)
    out: dict[int, int] = {}
    for i, e in enumerate(ranked):
        out[id(e)] = out[id(ranked[i - 1])] if i and e.median == ranked[i - 1].median else i + 1
    return out


def _skill_and_rank(entries: list[Entry]) -> None:
    for proto, ds in sorted({(e.protocol, e.dataset) for e in entries}):
        fracs = trained_fractions(entries, proto, ds)
        lr = {
            e.fraction: e.median
            for e in entries
            if e.protocol == proto and e.dataset == ds and e.model == LR and e.median
        }
        for e in entries:
            if e.protocol != proto or e.dataset != ds or e.median is None:
                continue
            ref = lr.get(e.fraction if e.fraction > 0 else (fracs[0] if fracs else -1))
            e.skill = None if not ref else 1.0 - e.median / ref
        if not fracs:  # zero-shot only (a test-only dataset): rank the zero-shot column itself
            r = _ranks(column(entries, proto, ds, 0.0))
            for e in column(entries, proto, ds, 0.0):
                e.rank = r.get(id(e))
            continue
        for i, f in enumerate(fracs):
            r = _ranks(column(entries, proto, ds, f))
            for e in column(entries, proto, ds, f):
                if e.fraction == f or (e.fraction == 0.0 and i == 0):
                    e.rank = r.get(id(e))


@dataclass
class Standing:
    """One row of the overall ranking of a protocol."""

    protocol: str
    model: str
    kind: str
    mean_rank: float
    n_columns: int
    n_datasets: int
    lr_ratio: float | None  # geometric mean of median / median(lr); < 1 beats lr
    position: int = 0


def overall(entries: list[Entry]) -> list[Standing]:
    """Mean rank over every (dataset, fraction) column of each protocol (see module docstring)."""
    out: list[Standing] = []
    for proto in sorted({e.protocol for e in entries}):
        ranks: dict[str, list[int]] = {}
        ratios: dict[str, list[float]] = {}
        dsets: dict[str, set[str]] = {}
        kinds = {e.model: e.kind for e in entries if e.protocol == proto}
        for ds in sorted({e.dataset for e in entries if e.protocol == proto}):
            fracs = trained_fractions(entries, proto, ds) or [0.0]
            lr = {
                e.fraction: e.median
                for e in entries
                if e.protocol == proto and e.dataset == ds and e.model == LR and e.median
            }
            for f in fracs:
                col = column(entries, proto, ds, f)
                r = _ranks(col)
                for e in col:
                    if id(e) not in r:
                        continue
                    ranks.setdefault(e.model, []).append(r[id(e)])
                    dsets.setdefault(e.model, set()).add(ds)
                    if lr.get(f) and e.median:
                        ratios.setdefault(e.model, []).append(math.log(e.median / lr[f]))
        rows = [
            Standing(
                protocol=proto,
                model=m,
                kind=kinds[m],
                mean_rank=float(np.mean(v)),
                n_columns=len(v),
                n_datasets=len(dsets[m]),
                lr_ratio=float(math.exp(np.mean(ratios[m]))) if ratios.get(m) else None,
            )
            for m, v in ranks.items()
        ]
        rows.sort(key=lambda s: (s.mean_rank, s.lr_ratio if s.lr_ratio is not None else math.inf, s.model))
        for i, s in enumerate(rows, 1):
            s.position = i
        out += rows
    return out


CSV_FIELDS = [
    "protocol",
    "dataset",
    "model",
    "kind",
    "fraction",
    "n",
    "n_na",
    "median",
    "min",
    "max",
    "q1",
    "q3",
    "mean",
    "std",
    "nmse_median",
    "skill",
    "rank",
    "leak",
]


def write_csv(
    entries: list[Entry], path: str | Path, extra: dict[tuple[str, str], dict[str, Any]] | None = None
) -> None:
    """The long table, one row per entry (what a user would load into pandas).

    ``extra`` adds per-(protocol, model) columns (the fev-style statistics) to every row of that
    model in that protocol, after the entry's own columns."""
    path = Path(path)
    extra = extra or {}
    extra_fields = list(dict.fromkeys(k for v in extra.values() for k in v))
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS + extra_fields)
        w.writeheader()
        for e in entries:
            d = asdict(e)
            d.update(extra.get((e.protocol, e.model), {}))
            w.writerow({k: ("" if d.get(k) is None else d[k]) for k in CSV_FIELDS + extra_fields})
    tmp.replace(path)


def dataset_tables(
    entries: list[Entry], protocol: str, dataset: str
) -> tuple[list[str], list[list[str]], list[list[str]]]:
    """(fraction headers, wide rows "median [min, max]" per fraction, detail rows) of one dataset."""
    mine = [e for e in entries if e.protocol == protocol and e.dataset == dataset]
    fracs = sorted({e.fraction for e in mine})
    models = sorted(
        {e.model for e in mine}, key=lambda m: min((e.rank or 999, e.median or math.inf) for e in mine if e.model == m)
    )
    wide = []
    for m in models:
        row = [m, next(e.kind for e in mine if e.model == m)]
        for f in fracs:
            e = next((e for e in mine if e.model == m and e.fraction == f), None)
            row.append("" if e is None else ("not applicable" if e.n == 0 and e.n_na else e.range_text()))
        wide.append(row)
    detail = []
    for e in sorted(mine, key=lambda e: (e.fraction, e.rank or 999, e.median or math.inf)):
        detail.append(
            [
                e.model,
                e.kind,
                pct(e.fraction),
                str(e.n),
                fmt(e.median),
                f"[{fmt(e.min)}, {fmt(e.max)}]",
                f"[{fmt(e.q1)}, {fmt(e.q3)}]",
                f"{fmt(e.mean)} ± {fmt(e.std)}",
                "–" if e.skill is None else f"{e.skill:+.2f}",
                "–" if e.rank is None else str(e.rank),
            ]
        )
    return [pct(f) for f in fracs], wide, detail


DETAIL_HEADER = [
    "model",
    "kind",
    "fraction",
    "runs",
    "median MSE",
    "[min, max]",
    "IQR",
    "mean ± std",
    "skill vs lr",
    "rank",
]


def md_table(header: list[str], rows: list[list[str]]) -> str:
    esc = [[c.replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)
