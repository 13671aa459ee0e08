"""The traced (``jit_model=True``) predict path gives the eager path's predictions."""

from __future__ import annotations

import numpy as np
import pytest

from dynfm.data.trajectory import TrajectorySet

# the first recipe's plain network: these tests are about the predict path, not the recipe
from dynfm.models.small_transformer import SmallTransformerR1 as SmallTransformer


def test_jit_predictions_equal_eager_and_follow_refits() -> None:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((6, 24, 3)).astype(np.float32).cumsum(1) * 0.1
    u = rng.standard_normal((6, 24, 1)).astype(np.float32)
    eager = SmallTransformer(seed=1, model_overrides={"n_layers": 2})
    jit = SmallTransformer(seed=1, model_overrides={"n_layers": 2}, jit_model=True, steps=3, val_every=3)
    jit.model.load_state_dict(eager.model.state_dict())
    a = eager.predict(x[:, :16], u[:, :16], u[:, 16:])
    b = jit.predict(x[:, :16], u[:, :16], u[:, 16:])
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
    assert len(jit._traced) == 1
    b1 = jit.predict(x[:1, :16], u[:1, :16], u[:1, 16:])  # a new shape is traced on its own
    np.testing.assert_allclose(b1, a[:1], rtol=1e-5, atol=1e-5)
    assert len(jit._traced) == 2
    ts = TrajectorySet.from_arrays(x, u, 0.1)
    jit.fit(ts, ts, seed=3)  # new weights: the traced copies must not survive
    eager.model = jit.model
    np.testing.assert_allclose(jit.predict(x[:, :16], u[:, :16], u[:, 16:]),
                               eager.predict(x[:, :16], u[:, :16], u[:, 16:]), rtol=1e-5, atol=1e-5)


def test_int8_predictions_track_fp32_and_are_rebuilt_after_fit() -> None:
    """Dynamic int8 quantization: close to fp32, jit or not, and never stale after fit."""
    from dynfm.training.synthetic import damped_oscillators

    train = damped_oscillators(16, 48, d_x=2, driven=True, seed=0)
    xc, uc, uf, _ = train.windows(24, 24)
    small = {"n_layers": 2}
    fast = {"steps": 30, "lr": 0.01, "warmup_steps": 1, "val_every": 100, "precision": "fp32"}

    def rel(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.linalg.norm(a - b) / np.linalg.norm(b))

    for jit in (False, True):
        ref = SmallTransformer(seed=0, model_overrides=small, **fast)
        q = SmallTransformer(seed=0, model_overrides=small, predict_precision="int8", jit_model=jit, **fast)
        a, b = ref.predict(xc, uc, uf), q.predict(xc, uc, uf)
        assert not np.array_equal(a, b)  # it really is another computation ...
        assert rel(b, a) < 0.1  # ... that stays close to fp32
        ref.fit(train, train.subset([]), seed=1)
        q.fit(train, train.subset([]), seed=1)  # the same training: the same new weights
        a2, b2 = ref.predict(xc, uc, uf), q.predict(xc, uc, uf)
        assert rel(a2, a) > 0.3  # training moved the predictions far ...
        assert rel(b2, a2) < 0.1  # ... and the int8 copy followed them
    with pytest.raises(ValueError, match="int8.*CPU only"):
        SmallTransformer(predict_precision="int8", device="cuda")
    with pytest.raises(ValueError, match="predict_precision must be one of fp32, bf16, int8"):
        SmallTransformer(predict_precision="fp16")
