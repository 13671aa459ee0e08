"""The traced (``jit_model=True``) predict path gives the eager path's predictions."""

from __future__ import annotations

import numpy as np

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.foundation import SmallTransformer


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
