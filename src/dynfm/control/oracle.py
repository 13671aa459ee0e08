"""The true plant as a `Predictor`: what MPC with the oracle plans with.

`dynfm.models.reference.Oracle` needs per-window ``params`` (a dataset's windows each have their own
cart-pole); in closed loop there is one plant, so this adapter closes over the task's parameters
and answers the plain ``predict(x_ctx, u_ctx, u_future)`` — the same call, the same batching, the
same controller code as every learned model. It is the upper bound of the controller: with it, MPC
fails only where sampling and the horizon fail.

Convention (as in the datasets and the oracle): ``x[k+1] = f(x[k], u[k])``, so the first predicted
state is driven by the *last context action* and the last future action is unused.
"""

from __future__ import annotations

import numpy as np

from dynfm.control.tasks import Task
from dynfm.systems.cartpole import rk4_step


class SimulatorPredictor:
    """``predict`` by rolling the task's RK4 plant out from the last context state, batched over B."""

    name = "oracle"
    kind = "reference"
    zero_shot = True
    n_params = 0

    def __init__(self, task: Task) -> None:
        self.task = task

    def fit(self, train: object, val: object, *, seed: int) -> None:
        """Nothing to learn: the plant is known."""

    def predict(self, x_ctx: np.ndarray, u_ctx: np.ndarray, u_future: np.ndarray) -> np.ndarray:
        x = np.asarray(x_ctx, dtype=np.float64)[:, -1]
        acts = np.concatenate([np.asarray(u_ctx)[:, -1:, 0], np.asarray(u_future)[:, :-1, 0]], axis=1)
        m = acts.shape[1]
        out = np.empty((x.shape[0], m, x.shape[1]), dtype=np.float32)
        for k in range(m):
            x = rk4_step(x, acts[:, k].astype(np.float64), self.task.plant, self.task.dt, self.task.substeps)
            out[:, k] = x
        return out
