"""The RKHS corpus generator, step by step (property tests with hypothesis)."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from dynfm.data.builders import BuildContext, ShardSpec
from dynfm.data.builders.rkhs import (
    RKHSBuilder,
    balance_bins,
    simulate_batch,
    total_variation,
    validate_generator,
)
from dynfm.data.trajectory import DataError
from dynfm.systems import simulator_from_params
from dynfm.systems.rkhs import RKHSVectorField, evaluate_portable, rkhs_norms, rkhs_norms_portable

REPO = Path(__file__).resolve().parents[1]

BASE = yaml.safe_load((REPO / "datasets" / "rkhs-pretrain" / "config.yaml").read_text())
CONTROL = yaml.safe_load((REPO / "datasets" / "rkhs-control" / "config.yaml").read_text())


def small_cfg(base: dict = BASE, **gen) -> dict:
    cfg = copy.deepcopy(base)
    cfg["generator"].update(batch=512, **gen)
    return cfg


def shard(cfg: dict, n: int = 300, seed: int = 7):
    ctx = BuildContext(cache_dir=REPO)
    return RKHSBuilder().build_shard(cfg, ShardSpec("train", 0, seed=seed, n=n), ctx)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31), norm_min=st.floats(0.1, 3.0), width=st.floats(0.0, 3.0))
def test_rescaled_norm_equals_target(seed: int, norm_min: float, width: float) -> None:
    g = validate_generator(small_cfg(norm_min=norm_min, norm_max=norm_min + width))
    sim = simulate_batch(np.random.default_rng(seed), g, 64, 64, 4, 1)
    got = rkhs_norms(sim["support"].astype(np.float64), sim["alpha"].astype(np.float64), sim["ell"], g["sigma2"])
    mask = sim["norm"] > 0
    np.testing.assert_allclose(got[mask], sim["norm"][mask], rtol=2e-3)
    assert np.all((sim["norm"][mask] >= norm_min - 1e-6) & (sim["norm"][mask] <= norm_min + width + 1e-5))
    # padded dimensions carry no function at all
    assert np.all(got[~mask] == 0)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31), tv_min=st.floats(0.2, 1.5), tv_span=st.floats(1.5, 6.0), frac=st.floats(0.5, 0.95))
def test_kept_trajectories_satisfy_tv_bounds_and_delta(seed: int, tv_min: float, tv_span: float, frac: float) -> None:
    cfg = small_cfg(tv_min=tv_min, tv_max=tv_min + tv_span, tv_delta=frac * tv_span)
    g = validate_generator(cfg)
    data = shard(cfg, n=200, seed=seed)
    assert len(data) == 200
    assert np.all(np.isfinite(data.x))
    x = data.x.astype(np.float64)
    tv = total_variation(x)
    c = g["context"]
    delta = np.abs(total_variation(x[:, :c]) - total_variation(x[:, c:]))
    assert np.all(tv >= g["tv_min"] - 1e-4) and np.all(tv <= g["tv_max"] + 1e-4)
    assert np.all(delta <= g["tv_delta"] + 1e-4)
    assert np.abs(np.abs(x).max()) <= g["x_guard"]


@pytest.mark.parametrize("base", [BASE, CONTROL], ids=["pretrain", "control"])
def test_euler_step_exact_and_stored_function_reproduces_trajectory(base: dict) -> None:
    data = shard(small_cfg(base), n=64, seed=3)
    for i in range(0, 64, 7):
        p = json.loads(data.params[i])
        d = p["d_x"]
        assert p["kind"] == "rkhs" and p["kernel"] == "rbf" and len(p["norm"]) == d
        field = RKHSVectorField.from_params(p, data.columns["f_support"][i], data.columns["f_alpha"][i])
        np.testing.assert_allclose(field.norms(), p["norm"], rtol=2e-3)
        x = data.x[i].astype(np.float64)
        u = data.u[i].astype(np.float64)
        # one step from each stored state: x[k+1] = x[k] + dt f(x[k], u[k])
        step = simulator_from_params(p, f_support=data.columns["f_support"][i], f_alpha=data.columns["f_alpha"][i])
        np.testing.assert_allclose(step(x[:-1], u[:-1]), x[1:], atol=2e-5, rtol=1e-5)
        # a full rollout from x[0] alone reproduces the whole trajectory
        roll = [x[0:1]]
        for k in range(x.shape[0] - 1):
            roll.append(step(roll[-1], u[k : k + 1]))
        np.testing.assert_allclose(np.concatenate(roll), x, atol=1e-3)
        assert np.all(x[:, d:] == 0), "padded dimensions must stay exactly zero"


def test_control_corpus_actions_matter() -> None:
    data = shard(small_cfg(CONTROL), n=64, seed=5)
    assert data.u.std() > 0.1 and np.abs(data.u).max() <= 1.0 + 1e-6
    i = 0
    p = json.loads(data.params[i])
    assert p["d_in"] == p["d_x"] + 1
    step = simulator_from_params(p, f_support=data.columns["f_support"][i], f_alpha=data.columns["f_alpha"][i])
    x = data.x[i, :1].astype(np.float64)
    assert not np.allclose(step(x, np.array([[1.0]])), step(x, np.array([[-1.0]])))


@settings(max_examples=40, deadline=None)
@given(counts=st.lists(st.integers(0, 60), min_size=2, max_size=12), data=st.data())
def test_balance_bins_keeps_exactly_n_and_flattens(counts: list[int], data) -> None:
    total = sum(counts)
    if total == 0:
        return
    n = data.draw(st.integers(1, total))
    bins = np.repeat(np.arange(len(counts)), counts)
    np.random.default_rng(0).shuffle(bins)
    chosen, cap = balance_bins(bins, len(counts), n)
    assert chosen.size == n and np.unique(chosen).size == n
    got = np.bincount(bins[chosen], minlength=len(counts))
    assert got.max() <= cap
    # a bin below the cap keeps every member: rare behaviour is never dropped
    for b, c in enumerate(counts):
        if c <= cap - 1:
            assert got[b] == c
    # and the cap is the smallest one that still leaves n rows
    assert np.minimum(counts, cap - 1).sum() < n


def test_same_seed_same_rows_other_seed_other_rows() -> None:
    cfg = small_cfg()
    a, b, c = shard(cfg, 100, seed=11), shard(cfg, 100, seed=11), shard(cfg, 100, seed=12)
    assert np.array_equal(a.x, b.x) and a.params == b.params
    assert not np.array_equal(a.x, c.x)


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("x_min", 3.0, "x_min"),
        ("norm_min", 9.0, "norm_min"),
        ("tv_min", 99.0, "tv_min"),
        ("dt", 0.0, "dt"),
        ("dt", -0.1, "dt"),
        ("lengthscale", [2.0, 1.0], "lengthscale"),
        ("n_support", 0, "n_support"),
        ("d_x", [5], "d_x"),
        ("sigma2", "big", "sigma2"),
    ],
)
def test_bad_generator_config_names_the_field(field: str, value, needle: str) -> None:
    cfg = small_cfg()
    cfg["generator"][field] = value
    with pytest.raises(DataError, match=f"generator.{needle}"):
        validate_generator(cfg)


def test_missing_generator_field_is_named() -> None:
    cfg = small_cfg()
    del cfg["generator"]["tv_delta"]
    with pytest.raises(DataError, match="tv_delta"):
        validate_generator(cfg)


def test_impossible_selection_is_a_clear_error() -> None:
    cfg = small_cfg(tv_min=500.0, tv_max=501.0, tv_delta=0.5, max_attempts_factor=2)
    with pytest.raises(DataError, match="passed the selection"):
        shard(cfg, n=50)


def test_the_portable_arithmetic_computes_the_same_field_and_norms() -> None:
    """``arith: portable`` (rkhs-control@v2) changes the rounding only: norms hit their targets, and
    the field agrees with a direct float64 computation to float64 accuracy."""
    g = validate_generator(small_cfg(CONTROL))
    assert g["arith"] == "portable" and validate_generator(small_cfg())["arith"] == "numpy"
    sim = simulate_batch(np.random.default_rng(3), g, 64, 64, 4, 1)
    sup, alp = sim["support"].astype(np.float64), sim["alpha"].astype(np.float64)
    got = rkhs_norms(sup, alp, sim["ell"], g["sigma2"])
    mask = sim["norm"] > 0
    np.testing.assert_allclose(got[mask], sim["norm"][mask], rtol=2e-3)
    np.testing.assert_allclose(rkhs_norms_portable(sup, alp, sim["ell"], g["sigma2"]), got, rtol=1e-12, atol=1e-12)
    z = np.random.default_rng(4).uniform(-2, 2, (64, 5)).astype(np.float32)
    sq = ((z[:, None, :].astype(np.float64) - sup) ** 2).sum(-1)
    ref = np.einsum("bn,bin->bi", np.exp(-sq / (2.0 * sim["ell"].astype(np.float64)[:, None] ** 2)), alp)
    np.testing.assert_allclose(evaluate_portable(z, sim["support"], sim["alpha"], sim["ell"], 1.0), ref,
                               rtol=1e-12, atol=1e-12)


def test_an_unknown_arithmetic_is_refused_naming_the_field() -> None:
    with pytest.raises(DataError, match=r"config\.yaml: generator\.arith must be one of \['numpy', 'portable'\]"):
        validate_generator(small_cfg(arith="fast"))
