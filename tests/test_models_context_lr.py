"""``context-lr``: the in-context fit alone is the feature the transformers read, and it learns in context."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dynfm import models
from dynfm.networks.transformer import TransformerConfig, build_features


def _linear_system(n: int, c: int, m: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """A damped oscillator with an input gain, a different one per window; noiseless."""
    rng = np.random.default_rng(seed)
    t = c + m
    x = np.zeros((n, t, 2))
    u = rng.normal(size=(n, t, 1))
    x[:, 0] = rng.normal(size=(n, 2))
    for i in range(n):
        w, z, g = rng.uniform(0.5, 2.0), rng.uniform(0.0, 0.3), rng.uniform(0.5, 2.0)
        a = np.eye(2) + 0.05 * np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
        b = 0.05 * np.array([0.0, g])
        for k in range(t - 1):
            x[i, k + 1] = a @ x[i, k] + b * u[i, k, 0]
    f = np.float32
    return x[:, :c].astype(f), u[:, :c].astype(f), u[:, c:].astype(f), x[:, c:].astype(f)


def test_it_is_the_context_fit_feature_of_the_networks() -> None:
    xc, uc, uf, _ = _linear_system(8, 32, 16)
    pred = models.get("context-lr").predict(xc, uc, uf)
    cfg = TransformerConfig(max_dx=4, max_du=2, context_fit=True)  # padded, as a network sees it
    x = torch.from_numpy(np.concatenate([xc, np.zeros_like(xc[:, :16])], axis=1))
    win = build_features(x, torch.from_numpy(np.concatenate([uc, uf], axis=1)), 32, cfg)
    feat = win.feats[:, 31:47, -cfg.d_fit :] * win.std[:, None] + win.mean[:, None]
    np.testing.assert_allclose(pred, feat[..., :2].numpy(), rtol=1e-4, atol=1e-5)


def test_it_learns_each_window_in_context_and_uses_the_actions() -> None:
    xc, uc, uf, xf = _linear_system(64, 32, 32)
    m = models.get("context-lr")
    m.fit(None, None, seed=0)  # nothing to learn
    pred = m.predict(xc, uc, uf)
    mse = ((pred - xf) ** 2).sum(-1).mean()
    persistence = ((xc[:, -1:] - xf) ** 2).sum(-1).mean()
    flipped = ((m.predict(xc, uc, -uf) - xf) ** 2).sum(-1).mean()
    assert mse < 0.2 * persistence and mse < 0.5 * flipped
    assert np.allclose(m.predict(xc[:5], uc[:5], uf[:5]), pred[:5], atol=1e-6)  # batching changes nothing


def test_bad_settings_and_inputs_are_named() -> None:
    with pytest.raises(ValueError, match="predict_batch_size"):
        models.get("context-lr", predict_batch_size=0)
    xc, uc, uf, _ = _linear_system(2, 8, 4)
    xc[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="x_ctx contains NaN"):
        models.get("context-lr").predict(xc, uc, uf)
