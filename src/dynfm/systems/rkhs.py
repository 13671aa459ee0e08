"""Vector fields sampled from a reproducing-kernel Hilbert space (the paper's synthetic dynamics).

Each state dimension i has its own scalar function ``f_i(z) = Σ_j α_ij k(z, s_j)`` with the RBF
kernel ``k(z, z') = σ² exp(−‖z − z'‖² / 2l²)``. Its RKHS norm is ``‖f_i‖² = α_iᵀ K α_i`` with
``K_jk = k(s_j, s_k)``; the generator rescales α_i so that the norm hits a target drawn uniformly
from ``[norm_min, norm_max]`` — the norm is what controls how "wild" the dynamics are. The input
``z`` is the state ``x`` (``rkhs-pretrain``) or the pair ``(x, u)`` (``rkhs-control``), and a
trajectory follows Euler steps ``x_{k+1} = x_k + Δt f(z_k)``.

Everything here is batched over trajectories: ``support [B, n, d_in]``, ``alpha [B, d_x, n]``,
one lengthscale per trajectory. A trajectory of a lower dimension lives in the leading
coordinates of a zero-padded array: its padded support coordinates and state start at zero and
its padded α rows are zero, so the padding never moves and never changes a kernel value.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from dynfm.systems.base import register_simulator


def rbf_gram(a: np.ndarray, b: np.ndarray, lengthscale: np.ndarray, sigma2: float) -> np.ndarray:
    """Batched kernel matrix: ``a [B, p, d]``, ``b [B, q, d]`` → ``[B, p, q]``."""
    sq = (a * a).sum(-1)[:, :, None] + (b * b).sum(-1)[:, None, :] - 2.0 * np.einsum("bpd,bqd->bpq", a, b)
    np.maximum(sq, 0.0, out=sq)
    ell = np.asarray(lengthscale, dtype=a.dtype).reshape(-1, 1, 1)
    return sigma2 * np.exp(-sq / (2.0 * ell * ell))


def rkhs_norms(support: np.ndarray, alpha: np.ndarray, lengthscale: np.ndarray, sigma2: float) -> np.ndarray:
    """``‖f_i‖_H = sqrt(α_iᵀ K α_i)`` per trajectory and dimension: ``[B, d_x]``."""
    gram = rbf_gram(support, support, lengthscale, sigma2)
    quad = np.einsum("bin,bnm,bim->bi", alpha, gram, alpha)
    return np.sqrt(np.maximum(quad, 0.0))


def evaluate(
    z: np.ndarray,
    support: np.ndarray,
    alpha: np.ndarray,
    lengthscale: np.ndarray,
    sigma2: float,
    s_sq: np.ndarray | None = None,
) -> np.ndarray:
    """The vector fields at one point each: ``z [B, d_in]`` → ``f(z) [B, d_x]``.

    ``‖z − s‖² = ‖z‖² + ‖s‖² − 2 z·s`` turns the work into one batched matmul, one exp and one
    contraction, done in place; ``s_sq = ‖s‖² [B, n]`` may be precomputed by a caller that
    evaluates the same fields many times (the Euler loop).
    """
    if s_sq is None:
        s_sq = (support * support).sum(-1)
    sq = np.matmul(support, z[:, :, None])[:, :, 0]
    sq *= -2.0
    sq += s_sq
    sq += (z * z).sum(-1, keepdims=True)
    np.maximum(sq, 0.0, out=sq)
    ell = np.asarray(lengthscale, dtype=z.dtype).reshape(-1, 1)
    sq *= -1.0 / (2.0 * ell * ell)
    np.exp(sq, out=sq)
    out = np.einsum("bn,bin->bi", sq, alpha)
    if sigma2 != 1.0:
        out *= sigma2
    return out


@dataclass
class RKHSVectorField:
    """One trajectory's true vector field, rebuilt from its stored ``params``/``f_support``/``f_alpha``.

    ``field(z)`` evaluates ``f`` at points ``z [P, d_in]`` (``d_in = d_x`` or ``d_x + d_u``);
    ``step(x, u)`` is the Euler step the corpus was generated with.
    """

    support: np.ndarray  # [n, d_in]
    alpha: np.ndarray  # [d_x, n]
    lengthscale: float
    sigma2: float
    dt: float
    d_x: int
    uses_action: bool

    @classmethod
    def from_params(cls, params: dict[str, Any] | str, f_support: Any, f_alpha: Any) -> RKHSVectorField:
        p = json.loads(params) if isinstance(params, str) else params
        n, d_in = int(p["n_support"]), int(p["d_in"])
        support = np.asarray(f_support, dtype=np.float64).reshape(n, d_in)
        alpha = np.asarray(f_alpha, dtype=np.float64).reshape(-1, n)
        return cls(
            support,
            alpha,
            float(p["lengthscale"]),
            float(p["sigma2"]),
            float(p["dt"]),
            alpha.shape[0],
            d_in > alpha.shape[0],
        )

    def __call__(self, z: np.ndarray) -> np.ndarray:
        z = np.atleast_2d(np.asarray(z, dtype=np.float64))
        sq = ((z[:, None, :] - self.support[None]) ** 2).sum(-1)
        k = self.sigma2 * np.exp(-sq / (2.0 * self.lengthscale**2))
        return k @ self.alpha.T

    def norms(self) -> np.ndarray:
        """The RKHS norm of each component function."""
        sq = ((self.support[:, None] - self.support[None]) ** 2).sum(-1)
        gram = self.sigma2 * np.exp(-sq / (2.0 * self.lengthscale**2))
        return np.sqrt(np.maximum(np.einsum("in,nm,im->i", self.alpha, gram, self.alpha), 0.0))

    def step(self, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Euler step for a batch ``x [B, ≥d_x]``: only the first ``d_x`` coordinates are the state."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        xs = x[:, : self.d_x]
        z = xs
        if self.uses_action:
            d_u = self.support.shape[1] - self.d_x
            z = np.concatenate([xs, np.atleast_2d(np.asarray(u, dtype=np.float64))[:, :d_u]], axis=1)
        out = x.copy()
        out[:, : self.d_x] = xs + self.dt * self(z)
        return out


@register_simulator("rkhs")
def _make(params: dict[str, Any]):
    field = RKHSVectorField.from_params(params, params["f_support"], params["f_alpha"])
    return field.step
