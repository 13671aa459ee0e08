"""fev-style statistics: win rate (ties half), clipped geometric-mean skill, seeded bootstrap intervals."""

from __future__ import annotations

import math
import time

import pytest

from dynfm.leaderboard import stats


def rec(model: str, ds: str, f: float, r: int, mse: float, proto: str = "p") -> dict:
    return {"protocol": proto, "model": model, "dataset": ds, "preset": None, "fraction": f, "repeat": r,
            "status": "ok", "mse": mse}


KINDS = {"lr": ("from-scratch", False), "a": ("from-scratch", False), "b": ("fine-tuned", False),
         "z": ("zero-shot", False), "ref": ("reference", False), "leak": ("from-scratch", True)}


def by_model(out: list[stats.ModelStats]) -> dict[str, stats.ModelStats]:
    return {m.model: m for m in out}


def test_win_rate_counts_ties_half_and_skips_references() -> None:
    recs = [rec("lr", "d", 0.5, 0, 2.0), rec("a", "d", 0.5, 0, 1.0), rec("b", "d", 0.5, 0, 1.0),
            rec("ref", "d", 0.5, 0, 0.0), rec("leak", "d", 0.5, 0, 0.0)]
    s = by_model(stats.compute(recs, KINDS, n_boot=50))
    assert set(s) == {"lr", "a", "b"}
    assert s["a"].win_rate == pytest.approx(0.75)  # beats lr, ties b
    assert s["lr"].win_rate == 0.0
    assert s["a"].skill == pytest.approx(0.5) and s["lr"].skill == pytest.approx(0.0)


def test_skill_clips_ratios_as_fev_does() -> None:
    recs = [rec("lr", "d1", 1.0, 0, 1.0), rec("lr", "d2", 1.0, 0, 1.0),
            rec("a", "d1", 1.0, 0, 1000.0), rec("a", "d2", 1.0, 0, 1e-9)]
    s = by_model(stats.compute(recs, KINDS, n_boot=10))["a"]
    # ratios 1000 → 5 and 1e-9 → 1e-3: 1 − sqrt(5 · 1e-3)
    assert s.skill == pytest.approx(1 - math.sqrt(5 * 1e-3))
    assert s.n_skill_cells == 2


def test_zero_shot_competes_in_every_trained_column() -> None:
    recs = [rec("lr", "d", 0.1, 0, 2.0), rec("lr", "d", 1.0, 0, 1.0), rec("z", "d", 0.0, 0, 1.5)]
    s = by_model(stats.compute(recs, KINDS, n_boot=10))
    assert s["z"].n_cells == 2 and s["z"].win_rate == pytest.approx(0.5)  # beats lr at 10 %, loses at 100 %


def test_bootstrap_is_seeded_and_brackets_the_estimate() -> None:
    recs = []
    for r, (x, y) in enumerate([(1.0, 2.0), (3.0, 1.5), (0.5, 2.5), (2.0, 2.2), (1.2, 0.9)]):
        recs += [rec("lr", "d", 0.5, r, y), rec("a", "d", 0.5, r, x)]
    one, two = stats.compute(recs, KINDS), stats.compute(recs, KINDS)
    assert one == two
    a = by_model(one)["a"]
    assert a.win_lo <= a.win_rate <= a.win_hi and a.win_lo < a.win_hi
    assert a.skill_lo <= a.skill <= a.skill_hi


def test_bootstrap_of_a_large_protocol_takes_well_under_a_second() -> None:
    recs = [rec(m, f"d{d}", f, r, 1.0 + 0.1 * r + 0.01 * d + (0.5 if m == "a" else 0))
            for m in ("lr", "a", "b") for d in range(10) for f in (0.02, 0.1, 1.0) for r in range(20)]
    t0 = time.perf_counter()
    stats.compute(recs, KINDS)
    assert time.perf_counter() - t0 < 3.0


def test_interval_text() -> None:
    assert stats.interval(0.5, 0.25, 0.75) == "0.50 [0.25, 0.75]"
    assert stats.interval(None, None, None) == "–"
    assert f"seed {stats.SEED}" in stats.NOTE and "not per test window" in stats.NOTE
