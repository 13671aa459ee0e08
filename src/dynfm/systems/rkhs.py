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

Two arithmetics (the generator's ``arith``, docs/design.md "Reproducible across CPUs"):
`rbf_gram` / `rkhs_norms` / `evaluate` are the ``numpy`` one that made the v1 corpora (float32,
numpy's SIMD ``exp`` and ``einsum``; the one dot product that went through BLAS is summed in the
order of the kernel that made the published bytes, `portable_math.dot_sgemv_skylakex`), and
`rkhs_norms_portable` / `evaluate_portable` the ``portable`` one (float64 inside, correctly
rounded operations only, every sum in index order): the same bits on every CPU.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from dynfm.systems.base import register_simulator
from dynfm.systems.portable_math import dot_sgemv_skylakex, exp_f64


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
    sq = _support_dot(support, z)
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


def _support_dot(support: np.ndarray, z: np.ndarray) -> np.ndarray:
    """``s_j · z`` per support point: ``[B, n]``, summed as the v1 corpora were.

    v1 computed it with ``np.matmul`` (OpenBLAS ``sgemv_t``), whose summation order depends on the
    kernel OpenBLAS picks for the CPU; the published bytes are those of a Skylake-X (AVX-512) CPU.
    For the shapes of the published corpora (float32, d_in = 4, or 5 with n a multiple of 16) that
    order is reproduced explicitly, so the v1 bytes no longer depend on the BLAS kernel; any other
    shape (a user's own config) keeps ``np.matmul``, and with it the kernel's order.
    """
    d_in, n = support.shape[2], support.shape[1]
    if support.dtype == np.float32 and z.dtype == np.float32 and (d_in == 4 or (d_in == 5 and n % 16 == 0)):
        return dot_sgemv_skylakex(support, z)
    return np.matmul(support, z[:, :, None])[:, :, 0]


def _sq_dist_portable(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``‖a_p − b_q‖²`` in float64 for ``a [B, p, d]``, ``b [B, q, d]`` → ``[B, p, q]``, summed over d in order."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    out = np.zeros((a.shape[0], a.shape[1], b.shape[1]), dtype=np.float64)
    diff = np.empty_like(out)
    for k in range(a.shape[2]):
        np.subtract(a[:, :, None, k], b[:, None, :, k], out=diff)
        diff *= diff
        out += diff
    return out


def _kernel_portable(sq: np.ndarray, lengthscale: np.ndarray, sigma2: float) -> np.ndarray:
    """``σ² exp(−sq / 2l²)`` in float64 with one lengthscale per leading row (`portable_math.exp_f64`)."""
    ell = np.asarray(lengthscale, dtype=np.float64).reshape((-1,) + (1,) * (sq.ndim - 1))
    arg = sq * (-0.5 / (ell * ell))
    k = exp_f64(arg)
    if sigma2 != 1.0:
        k *= float(sigma2)
    return k


def rkhs_norms_portable(support: np.ndarray, alpha: np.ndarray, lengthscale: np.ndarray, sigma2: float) -> np.ndarray:
    """`rkhs_norms` in the ``portable`` arithmetic: ``sqrt(α_iᵀ K α_i)`` ``[B, d_x]`` in float64.

    ``(K α_i)_j = Σ_m K_jm α_im`` and ``Σ_j α_ij (K α_i)_j`` are explicit loops in index order, so
    no BLAS kernel and no einsum loop decides the summation order.
    """
    gram = _kernel_portable(_sq_dist_portable(support, support), lengthscale, sigma2)  # [B, n, n]
    a = np.asarray(alpha, dtype=np.float64)  # [B, d_x, n]
    n = gram.shape[1]
    ka = gram[:, None, :, 0] * a[:, :, 0, None]  # [B, d_x, n]: (K α_i)_j, m = 0 first
    for m in range(1, n):
        ka += gram[:, None, :, m] * a[:, :, m, None]
    quad = a[:, :, 0] * ka[:, :, 0]
    for j in range(1, n):
        quad += a[:, :, j] * ka[:, :, j]
    return np.sqrt(np.maximum(quad, 0.0))


def evaluate_portable(z: np.ndarray, support: np.ndarray, alpha: np.ndarray, lengthscale: np.ndarray,
                      sigma2: float) -> np.ndarray:
    """`evaluate` in the ``portable`` arithmetic: ``f(z) [B, d_x]`` in float64.

    ``‖z − s_j‖²`` is summed over the coordinates directly (not expanded into a dot product), the
    kernel is `portable_math.exp_f64`, and ``Σ_j α_ij k_j`` runs over the support points in
    index order.
    """
    sq = _sq_dist_portable(z[:, None, :], support)[:, 0, :]  # [B, n]
    k = _kernel_portable(sq, lengthscale, sigma2)
    a = np.asarray(alpha, dtype=np.float64)
    out = k[:, 0, None] * a[:, :, 0]
    for j in range(1, k.shape[1]):
        out += k[:, j, None] * a[:, :, j]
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
