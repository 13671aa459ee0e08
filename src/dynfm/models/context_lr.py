"""``context-lr``: the in-context least-squares fit that the second recipe's transformers read, alone.

Per window, ridge least squares of ``x[t+1] - x[t]`` on ``(x[t], u[t], 1)`` over the context pairs
(in the window's own normalized units), rolled out over the horizon with the given actions — what
``lr`` does with a training set, done with the 32 context steps alone. It is exactly the feature
``TransformerConfig.context_fit`` adds to every token (the same `build_features` computes it), so
its row on the leaderboard says how much `fm-pre`, `fm-ft`, `st` and `fm-pre-mech` add beyond the
input they are given. No parameters, no training, zero-shot everywhere; nothing is chosen on any
split (the ridge and the clip are the network feature's constants).
"""

from __future__ import annotations

import numpy as np

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.base import BuiltinModel, check_predict_inputs


class ContextLR(BuiltinModel):
    """``context-lr``: each window's own ridge fit, rolled out (`dynfm.networks.transformer.context_fit_rollout`)."""

    name = "context-lr"
    kind = "reference"
    zero_shot = True
    published = True
    n_params = 0

    def __init__(self, predict_batch_size: int = 1024) -> None:
        if int(predict_batch_size) < 1:
            raise ValueError(f"context-lr: predict_batch_size must be >= 1, got {predict_batch_size}")
        self.predict_batch_size = int(predict_batch_size)

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Nothing to learn: the fit is per window, from its context."""

    def predict(self, x_ctx: np.ndarray, u_ctx: np.ndarray, u_future: np.ndarray) -> np.ndarray:
        import torch

        from dynfm.networks.transformer import TransformerConfig, build_features

        x, u, uf = check_predict_inputs(x_ctx, u_ctx, u_future)
        b, c, dx = x.shape
        m = uf.shape[1]
        cfg = TransformerConfig(max_dx=dx, max_du=max(u.shape[-1], 1), context_fit=True)
        out = np.empty((b, m, dx), dtype=np.float32)
        with torch.no_grad():
            for lo in range(0, b, self.predict_batch_size):
                hi = min(lo + self.predict_batch_size, b)
                xs = torch.from_numpy(np.concatenate([x[lo:hi], np.zeros((hi - lo, m, dx), np.float32)], axis=1))
                us = torch.from_numpy(np.concatenate([u[lo:hi], uf[lo:hi]], axis=1))
                win = build_features(xs, us, c, cfg)
                fit = win.feats[..., -cfg.d_fit :]  # the context_fit block: position t predicts x[t+1]
                pred = fit[:, c - 1 : c + m - 1] * win.std[:, None] + win.mean[:, None]
                out[lo:hi] = pred[..., :dx].numpy()
        return out
