"""lr, fnn and the reference predictors: closed-form LR, rollouts, parroting, the oracle."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dynfm import models
from dynfm.data.trajectory import TrajectorySet
from dynfm.models.linear import LinearRegression
from dynfm.models.reference import Oracle, Parrot, Persistence
from dynfm.systems import register_simulator
from dynfm.training.synthetic import damped_oscillators


def _design_by_loops(x: np.ndarray, u: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """The LR design matrix written out the slow, obvious way (independent of window_design)."""
    rows, tgts = [], []
    for i in range(x.shape[0]):
        for k in range(x.shape[1] - w):
            feats = [x[i, k + j, d] for j in range(w) for d in range(x.shape[2])]
            feats += [u[i, k + j, d] for j in range(w) for d in range(u.shape[2])]
            rows.append(feats + [1.0])
            tgts.append(x[i, k + w])
    return np.asarray(rows, np.float64), np.asarray(tgts, np.float64)


@pytest.fixture(scope="module")
def driven() -> TrajectorySet:
    return damped_oscillators(24, 40, d_x=2, driven=True, seed=5)


def test_lr_equals_closed_form_least_squares(driven: TrajectorySet) -> None:
    w = 6
    lr = LinearRegression(window=w)
    lr.fit(driven, None, seed=0)
    feats, tgt = _design_by_loops(driven.x, driven.u, w)
    ref = np.linalg.lstsq(feats, tgt, rcond=None)[0]
    assert np.allclose(lr.coef, ref, atol=1e-8)
    assert lr.n_params == ref.size
    # the chunked Gram-matrix path (large data) gives the same predictions
    big = LinearRegression(window=w, max_design_elems=500)
    big.fit(driven, None, seed=0)
    assert np.allclose(feats @ big.coef, feats @ ref, atol=1e-6)


def test_lr_ridge_matches_its_closed_form(driven: TrajectorySet) -> None:
    lam, w = 0.5, 4
    lr = LinearRegression(window=w, ridge=lam)
    lr.fit(driven, None, seed=0)
    feats, tgt = _design_by_loops(driven.x, driven.u, w)
    reg = np.eye(feats.shape[1]) * lam
    reg[-1, -1] = 0.0
    ref = np.linalg.solve(feats.T @ feats + reg, feats.T @ tgt)
    assert np.allclose(lr.coef, ref, atol=1e-6)


def _one_linear_system(n: int, seed: int) -> TrajectorySet:
    """Trajectories of one fixed system x[k+1] = A x[k] + B u[k] (float64 before storage)."""
    a = np.array([[0.98, 0.1], [-0.15, 0.95]])
    b = np.array([[0.0], [0.1]])
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 40, 2))
    u = rng.normal(size=(n, 40, 1))
    x[:, 0] = rng.normal(size=(n, 2))
    for k in range(39):
        x[:, k + 1] = x[:, k] @ a.T + u[:, k] @ b.T
    return TrajectorySet.from_arrays(x, u, 0.1)


def test_lr_rollout_is_iterative_and_exact_on_a_linear_system() -> None:
    lr = LinearRegression(window=1)  # x[k+1] = A x[k] + B u[k] is exactly linear in one pair
    lr.fit(_one_linear_system(20, 0), None, seed=0)
    test = _one_linear_system(5, 9)
    xc, uc, uf, xf = test.windows(20, 20)
    pred = lr.predict(xc, uc, uf)
    assert pred.shape == xf.shape
    assert np.abs(pred - xf).max() < 1e-3
    # manual rollout with the fitted weights
    s = xc[:, -1].astype(np.float64)
    acts = np.concatenate([uc[:, -1:], uf[:, :-1]], 1)
    for t in range(20):
        s = np.concatenate([s, acts[:, t], np.ones((5, 1))], 1) @ lr.coef
        assert np.allclose(pred[:, t], s, atol=1e-5)


def test_lr_short_context_and_mismatched_dims(driven: TrajectorySet) -> None:
    lr = LinearRegression(window=32)
    lr.fit(driven, None, seed=0)
    assert lr.w == 32
    xc, uc, uf, _ = driven.windows(8, 16)  # c = 8 < window
    assert np.isfinite(lr.predict(xc, uc, uf)).all()
    with pytest.raises(ValueError, match="fitted for d_x=2"):
        lr.predict(np.zeros((1, 8, 3)), np.zeros((1, 8, 1)), np.zeros((1, 4, 1)))
    with pytest.raises(RuntimeError, match="before fit"):
        LinearRegression().predict(xc, uc, uf)
    with pytest.raises(ValueError, match="empty"):
        LinearRegression().fit(driven.subset([]), None, seed=0)


def test_fnn_architecture_and_training(driven: TrajectorySet) -> None:
    val = damped_oscillators(8, 40, d_x=2, driven=True, seed=6)
    fnn = models.get("fnn", window=8, max_epochs=3, steps_per_epoch=20)
    fnn.fit(driven, val, seed=0)
    d_in = 8 * 3
    assert fnn.n_params == (d_in * 128 + 128) + (128 * 64 + 64) + (64 * 32 + 32) + (32 * 2 + 2)
    assert len(fnn.history) == 3 and all("val_loss" in h for h in fnn.history)
    xc, uc, uf, xf = val.windows(20, 20)
    pred = fnn.predict(xc, uc, uf)
    assert pred.shape == xf.shape and np.isfinite(pred).all()
    with pytest.raises(ValueError, match="NaN"):
        fnn.predict(np.full_like(xc, np.nan), uc, uf)


def test_persistence_repeats_the_last_state() -> None:
    x = np.random.randn(3, 10, 2).astype(np.float32)
    out = Persistence().predict(x, np.zeros((3, 10, 1)), np.zeros((3, 5, 1)))
    assert np.array_equal(out, np.repeat(x[:, -1:], 5, 1))


def test_parrot_continues_a_periodic_context_exactly() -> None:
    period, c, m = 7, 30, 20
    t = np.arange(c + m)
    rng = np.random.default_rng(0)
    pattern = rng.normal(size=(period, 2))
    x = pattern[t % period][None].astype(np.float32)
    out = Parrot(motif=3).predict(x[:, :c], np.zeros((1, c, 1)), np.zeros((1, m, 1)))
    assert np.allclose(out, x[:, c:])
    # and is not simply persistence
    assert not np.allclose(out, np.repeat(x[:, c - 1 : c], m, 1))


@register_simulator("test-linear")
def _linear_sim(params: dict):
    a = np.asarray(params["A"])
    b = np.asarray(params.get("B", np.zeros((a.shape[0], 1))))
    scale = float(params.get("scale", 1.0))
    return lambda x, u: scale * (x @ a.T + u @ b.T)


def test_oracle_runs_the_true_simulator() -> None:
    a = [[0.99, 0.1], [-0.1, 0.99]]
    bm = [[0.0], [0.1]]
    rng = np.random.default_rng(0)
    x = np.zeros((3, 40, 2))
    u = rng.normal(size=(3, 40, 1))
    x[:, 0] = rng.normal(size=(3, 2))
    for k in range(39):
        x[:, k + 1] = x[:, k] @ np.asarray(a).T + u[:, k] @ np.asarray(bm).T
    params = [json.dumps({"kind": "test-linear", "A": a, "B": bm})] * 3
    oracle = models.get("oracle")
    assert oracle.needs_params and oracle.n_params == 0
    assert oracle.applies_to({"has_simulator": True}) and not oracle.applies_to({"source": "recorded"})
    out = oracle.predict(x[:, :20], u[:, :20], u[:, 20:], params=params)
    assert np.allclose(out, x[:, 20:], atol=1e-5)
    # per-window arrays outside params arrive through extra (the RKHS corpora's f_support/f_alpha)
    out2 = oracle.predict(x[:, :20], u[:, :20], u[:, 20:], params=params, extra={"scale": [1.0, 2.0, 1.0]})
    assert np.allclose(out2[0], out[0]) and not np.allclose(out2[1], out[1])
    with pytest.raises(ValueError, match="needs params"):
        Oracle().predict(x[:, :20], u[:, :20], u[:, 20:])


def test_oracle_on_the_rkhs_corpus_layout() -> None:
    """An RKHS row: params + f_support/f_alpha as extra, x padded to 4 with its true d_x."""
    pytest.importorskip("dynfm.systems.rkhs")
    from dynfm.systems.rkhs import RKHSVectorField

    rng = np.random.default_rng(1)
    n, d = 5, 2
    support = rng.uniform(-2, 2, size=(n, d))
    alpha = rng.normal(size=(d, n))
    params = {
        "kind": "rkhs",
        "kernel": "rbf",
        "lengthscale": 1.0,
        "sigma2": 1.0,
        "n_support": n,
        "d_in": d,
        "dt": 0.05,
        "norm": [1.0, 1.0],
    }
    try:
        field = RKHSVectorField.from_params(params, support.ravel(), alpha.ravel())
    except (KeyError, TypeError) as exc:  # pragma: no cover - a different params schema
        pytest.skip(f"rkhs params schema differs: {exc}")
    x = np.zeros((1, 24, 4))
    x[0, 0, :d] = [0.3, -0.2]
    for k in range(23):
        x[0, k + 1, :d] = field.step(x[0, k : k + 1, :d])[0, :d]
    extra = {"f_support": [support.ravel()], "f_alpha": [alpha.ravel()], "d_x": [d]}
    out = Oracle().predict(
        x[:, :12], np.zeros((1, 12, 1)), np.zeros((1, 12, 1)), params=[json.dumps(params)], extra=extra
    )
    assert np.allclose(out[0, :, :d], x[0, 12:, :d], atol=1e-5)
    assert np.all(out[0, :, d:] == 0)


def test_oracle_says_when_rkhs_arrays_are_missing() -> None:
    pytest.importorskip("dynfm.systems.rkhs")
    params = {
        "kind": "rkhs",
        "kernel": "rbf",
        "lengthscale": 1.0,
        "sigma2": 1.0,
        "n_support": 2,
        "d_in": 1,
        "dt": 0.05,
        "norm": [1.0],
    }
    with pytest.raises(ValueError, match="pass the dataset's per-row columns as extra"):
        Oracle().predict(np.zeros((1, 4, 1)), np.zeros((1, 4, 1)), np.zeros((1, 2, 1)), params=[json.dumps(params)])
