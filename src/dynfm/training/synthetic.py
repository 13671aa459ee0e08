"""Small synthetic systems for tests, smoke runs and a fallback pretraining corpus.

They exist so that training and the models can be exercised without building a dataset: linear
damped oscillators (optionally driven), in blocks of 2-d subsystems, integrated exactly (matrix
exponential of each block), so ``x[k+1] = A x[k] + B u[k]`` holds to float precision.
"""

from __future__ import annotations

import numpy as np

from dynfm.data.trajectory import TrajectorySet


def damped_oscillators(
    n: int,
    length: int = 64,
    *,
    d_x: int = 2,
    d_u: int = 1,
    driven: bool = False,
    dt: float = 0.1,
    seed: int = 0,
    mixed_dims: bool = False,
) -> TrajectorySet:
    """``n`` trajectories of damped oscillators with random frequency, damping and start.

    ``d_x`` must be even (pairs of position/velocity). With ``mixed_dims`` each row gets a random
    even true dimension ``<= d_x``, the rest zero-padded, and ``extra["d_x"]`` records it — the
    layout of the ``rkhs-pretrain`` corpus. With ``driven`` the first action channel is a random
    smooth force on every oscillator's velocity.
    """
    if d_x % 2:
        raise ValueError(f"damped_oscillators: d_x must be even, got {d_x}")
    rng = np.random.default_rng(seed)
    x = np.zeros((n, length, d_x), dtype=np.float64)
    u = np.zeros((n, length, d_u), dtype=np.float64)
    dims = np.full(n, d_x, dtype=np.int64)
    if mixed_dims:
        dims = 2 * rng.integers(1, d_x // 2 + 1, size=n)
    for i in range(n):
        k = int(dims[i])
        a = np.zeros((k, k))
        for j in range(0, k, 2):
            w = rng.uniform(0.5, 3.0)
            zeta = rng.uniform(0.0, 0.3)
            a[j, j + 1] = 1.0
            a[j + 1, j] = -(w**2)
            a[j + 1, j + 1] = -2 * zeta * w
        # Exact discretization via eigendecomposition (A is diagonalizable for these blocks).
        evals, evecs = np.linalg.eig(a * dt)
        ad = np.real(evecs @ np.diag(np.exp(evals)) @ np.linalg.inv(evecs))
        s = rng.normal(0, 1.0, size=k)
        if driven:
            force = np.cumsum(rng.normal(0, 0.3, size=length))
            force = force - np.linspace(0, force[-1], length)
            u[i, :, 0] = force
        bvec = np.zeros(k)
        bvec[1::2] = dt
        for t in range(length):
            x[i, t, :k] = s
            s = ad @ s + bvec * u[i, t, 0]
    ts = TrajectorySet.from_arrays(
        x.astype(np.float32), u.astype(np.float32), dt, meta={"dataset": "synthetic-oscillators"}
    )
    ts.extra["d_x"] = dims
    return ts
