"""``scaler_stats``: which statistics the transformers standardize with, and the study that says whether it matters."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from dynfm.data.trajectory import TrajectorySet, compute_stats
from dynfm.models.small_transformer import SmallTransformer
from dynfm.training.synthetic import damped_oscillators

REPO = Path(__file__).resolve().parents[1]
TINY = {"d_model": 16, "n_layers": 1, "n_heads": 2, "d_ff": 32, "residual": True}
TRAIN = {"steps": 2, "epochs": None, "batch_size": 4, "val_every": 2, "precision": "fp32"}


def _study() -> object:
    spec = importlib.util.spec_from_file_location("ablate_scaler_stats", REPO / "perf" / "ablate_scaler_stats.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _pool_and_subset() -> tuple[TrajectorySet, TrajectorySet]:
    """A pool whose statistics (``stats``, as a manifest gives them) differ from its first rows'."""
    pool = damped_oscillators(24, 40, d_x=2, driven=True, seed=0)
    pool = TrajectorySet.from_arrays(pool.x * np.linspace(1, 8, 24)[:, None, None].astype(np.float32), pool.u, 0.1)
    pool.stats = compute_stats(pool.x, pool.u)
    return pool, pool.subset(np.arange(4))  # a subset keeps the pool's stats, as a fraction subset does


@pytest.mark.parametrize("setting", ["pool", "subset"])
def test_the_fit_standardizes_with_the_statistics_it_is_told_and_says_which(setting: str) -> None:
    pool, sub = _pool_and_subset()
    model = SmallTransformer(model_overrides=TINY, scaler_stats=setting, **TRAIN)
    model.fit(sub, sub, seed=0)
    own = compute_stats(sub.x, sub.u)
    want = pool.stats if setting == "pool" else own
    assert np.allclose(model.scaler.x_std, want["x_std"], rtol=1e-5)
    assert np.allclose(model.scaler.u_mean, want["u_mean"], atol=1e-6)
    assert not np.allclose(pool.stats["x_std"], own["x_std"], rtol=0.05)  # the two settings really differ here
    assert model.fit_info()["scaler_stats"] == setting
    assert SmallTransformer(model_overrides=TINY, standardize=False, **TRAIN).scaler_stats == "pool"


def test_the_default_is_what_every_published_record_used_and_a_typo_names_the_option() -> None:
    from dynfm import models

    assert models.get("st", **TRAIN).scaler_stats == "pool"
    assert models.get("fm-ft").scaler_stats == "pool"
    with pytest.raises(ValueError, match="st: scaler_stats must be one of pool, subset, got 'full'"):
        models.get("st", scaler_stats="full")


def test_the_study_table_in_the_docs_is_the_committed_study() -> None:
    """docs/recipe.md and the three cards carry the table `perf/ablate_scaler_stats.py --report` makes of
    the committed file; every fit of it ran on validation windows at quick-steps' budget."""
    study = _study()
    rows = study.load_rows(study.RESULTS)
    assert {r["scaler_stats"] for r in rows} == {"pool", "subset"}
    assert {r["model"] for r in rows} >= {"st"} and {r["dataset"] for r in rows} == set(study.DATASETS)
    from dynfm.harness.protocol_files import load_protocol

    steps = load_protocol("quick-steps")
    for r in rows:
        assert r["fraction"] == 0.02 and r["repeat"] == 0 and r["protocol_sha256"] == steps.sha256
        assert r["fit"]["scaler_stats"] == r["scaler_stats"] and r["budget"] == steps.budget(r["model"])
        assert np.allclose(r["scaler_x_std"], r["pool_x_std"]) == (r["scaler_stats"] == "pool")
    table = study.report(study.RESULTS)
    for md in ("docs/recipe.md", "baselines/st/README.md", "baselines/fm-ft/README.md",
               "baselines/fm-ft-mech/README.md"):
        text = (REPO / md).read_text()
        assert study.BEGIN in text and study.END in text, f"{md}: no scaler-stats block"
        block = text.split(study.BEGIN, 1)[1].split(study.END, 1)[0].strip()
        assert block == table, f"{md}: the scaler-stats table differs from perf/results/scaler_stats.jsonl; " \
            "rerun perf/ablate_scaler_stats.py --report perf/results/scaler_stats.jsonl --readme ..."


def test_what_the_recipe_says_of_st_is_the_tables_verdict() -> None:
    study = _study()
    (st_row,) = [line for line in study.report(study.RESULTS).splitlines() if line.startswith("| `st` |")]
    text = " ".join((REPO / "docs" / "recipe.md").read_text().split())
    if "For `st` the subset's statistics are worse on every paper dataset" in text:
        assert "| matters: subset worse on all 4" in st_row, st_row


def test_the_verdict_rule() -> None:
    study = _study()
    assert study.verdict([0.19, 0.002, 0.035, 0.064], 4).startswith("matters: subset worse on all 4")
    assert study.verdict([-0.05, -0.03, -0.1, -0.021], 4).startswith("matters: subset better")
    assert study.verdict([0.05, -0.01, 0.1, 0.03], 4).startswith("no consistent change")
    assert study.verdict([0.01, 0.005, 0.01, 0.002], 4) == "no consistent change (geometric mean +0.7 %)"
    assert study.verdict([0.05], 4) == "incomplete (1 of 4)"
