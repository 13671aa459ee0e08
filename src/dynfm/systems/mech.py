"""Mechanical-structure RKHS fields: ``q̈ = f(q, q̇, u)`` with ``k`` generalized coordinates.

The ``rkhs-mech`` corpus keeps the paper's RKHS recipe for the unknown part of the dynamics and
adds the structure every evaluation system has (a position's derivative is a velocity state):

    q̈ = −K q − C q̇ − diag(c₂) (q ⊙ q) ⊙ q̇ + B u + f(q, q̇/ω, u)

* ``K`` (``stiffness``, ``[k, k]``): symmetric, eigenvalues of either sign or zero — stable
  oscillators, inverted-pendulum-like unstable equilibria and free coordinates (a cart);
* ``C`` (``damping``) and ``c₂`` (``damping_q2``): viscous damping; a negative linear and a
  positive quadratic term make a van der Pol limit cycle;
* ``B`` (``input_gain``, ``[k, d_u]``): a direct input gain, so an input moves the state at once
  instead of only through a smooth kernel term (where a model can afford to ignore it);
* ``f_i(z) = Σ_j α_ij σ² exp(−‖z − s_j‖² / 2l²)``: one RBF-kernel RKHS function per coordinate
  on the joint space ``z = (q, q̇/ω, u)``. The velocity is divided by the trajectory's frequency
  scale ``ω`` so the kernel sees positions and rates in the same units, whatever the time scale.

A sample period ``dt`` is ``substeps`` steps of semi-implicit (symplectic) Euler,
``q̇ ← q̇ + h q̈(q, q̇, u); q ← q + h q̇`` with ``h = dt / substeps`` and ``u`` held (zero-order
hold, as a digital controller applies it). Symplectic Euler keeps an undamped oscillator's
energy bounded, which explicit Euler does not, at one field evaluation per substep.

Canonical state order is ``[q_1 … q_k, q̇_1 … q̇_k]``; a stored row may hold it in another order
(``params["order"]``: stored column ``j`` is canonical coordinate ``order[j]``).

`MechField` is batched: every parameter has a leading axis ``B`` (one trajectory each) and the
states are lists of ``[B]`` vectors (one per coordinate), the layout that keeps numpy's inner
loops contiguous. A field with ``B = 1`` broadcasts over any number of states, which is how the
registered simulator (``params["kind"] == "rkhs-mech"``) steps a batch of states of one row.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from dynfm.systems.base import Stepper, register_simulator


def rkhs_norms(support: np.ndarray, alpha: np.ndarray, lengthscale: np.ndarray, sigma2: float) -> np.ndarray:
    """``‖f_i‖_H = sqrt(α_iᵀ K α_i)`` for ``support [B, n, d]``, ``alpha [B, k, n]``: ``[B, k]``.

    The same quantity as `dynfm.systems.rkhs.rkhs_norms`, computed support-major (``[n, n, B]``,
    the batch innermost) because the generator calls it for every candidate, where the batched
    einsum there was a tenth of the generation time.
    """
    s = np.ascontiguousarray(np.moveaxis(support, 0, -1))  # [n, d, B]
    sq = np.zeros((s.shape[0], s.shape[0], s.shape[2]), dtype=s.dtype)
    for d in range(s.shape[1]):
        diff = s[:, None, d, :] - s[None, :, d, :]
        diff *= diff
        sq += diff
    ell = np.asarray(lengthscale, dtype=s.dtype).reshape(-1)
    sq *= -0.5 / (ell * ell)
    gram = np.exp(sq, out=sq)
    gram *= s.dtype.type(sigma2)
    a = np.ascontiguousarray(np.moveaxis(alpha, 0, -1))  # [k, n, B]
    out = np.empty((a.shape[2], a.shape[0]), dtype=np.float64)
    for i in range(a.shape[0]):
        quad = (a[i][:, None, :] * gram * a[i][None, :, :]).sum(axis=(0, 1))
        out[:, i] = np.sqrt(np.maximum(quad, 0.0))
    return out


class MechField:
    """The accelerations and the integrator of ``B`` mechanical fields with the same ``k`` and ``d_u``.

    Arrays (leading axis ``B``): ``dt``, ``omega`` ``[B]``; ``stiffness``, ``damping``
    ``[B, k, k]``; ``damping_q2`` ``[B, k]``; ``input_gain`` ``[B, k, d_u]``; ``support``
    ``[B, n, 2k + d_u]``; ``alpha`` ``[B, k, n]``; ``lengthscale`` ``[B]``. ``dtype`` is the
    arithmetic precision (float32 for the generator, float64 for the oracle).
    """

    def __init__(
        self,
        *,
        k: int,
        d_u: int,
        dt: np.ndarray,
        substeps: int,
        omega: np.ndarray,
        stiffness: np.ndarray,
        damping: np.ndarray,
        damping_q2: np.ndarray,
        input_gain: np.ndarray,
        support: np.ndarray,
        alpha: np.ndarray,
        lengthscale: np.ndarray,
        sigma2: float,
        dtype: type = np.float32,
    ) -> None:
        if substeps < 1:
            raise ValueError(f"MechField: substeps must be >= 1, got {substeps}")
        self.k, self.d_u, self.substeps, self.dtype = int(k), int(d_u), int(substeps), dtype
        d_in = 2 * self.k + self.d_u
        support = np.asarray(support, dtype=dtype)
        if support.shape[-1] != d_in:
            raise ValueError(f"MechField: support has {support.shape[-1]} coordinates, k={k}, d_u={d_u} need {d_in}")

        def col(a: Any) -> np.ndarray:
            return np.ascontiguousarray(np.asarray(a, dtype=dtype).reshape(-1))

        self.h = col(np.asarray(dt, dtype=np.float64) / self.substeps)
        self.inv_omega = col(1.0 / np.asarray(omega, dtype=np.float64))
        K = np.asarray(stiffness, dtype=dtype)
        C = np.asarray(damping, dtype=dtype)
        G = np.asarray(input_gain, dtype=dtype).reshape(K.shape[0], self.k, self.d_u)
        self.K = [[col(K[:, i, j]) for j in range(self.k)] for i in range(self.k)]
        self.C = [[col(C[:, i, j]) for j in range(self.k)] for i in range(self.k)]
        self.c2 = [col(np.asarray(damping_q2, dtype=dtype)[:, i]) for i in range(self.k)]
        self.G = [[col(G[:, i, m]) for m in range(self.d_u)] for i in range(self.k)]
        self.has_q2 = bool(np.any(np.asarray(damping_q2) != 0))
        # RBF kernel in expanded form, support-major [n, B] so every pass is contiguous:
        # -|z - s|²/2l² = (-|s|²/2l²) + Σ_d z_d (s_d / l²) - |z|²/2l²
        ell = np.asarray(lengthscale, dtype=np.float64).reshape(-1)
        inv_l2 = 1.0 / (ell * ell)
        s64 = support.astype(np.float64)
        self.s_scaled = [np.ascontiguousarray((s64[:, :, d] * inv_l2[:, None]).T.astype(dtype)) for d in range(d_in)]
        self.s_const = np.ascontiguousarray((-0.5 * (s64 * s64).sum(-1) * inv_l2[:, None]).T.astype(dtype))
        self.half_inv_l2 = col(0.5 * inv_l2)
        a = np.asarray(alpha, dtype=np.float64) * float(sigma2)
        self.alpha = [np.ascontiguousarray(a[:, i, :].T.astype(dtype)) for i in range(self.k)]  # [n, B] each

    # ------------------------------------------------------------------ the field
    def rkhs(self, z: list[np.ndarray]) -> list[np.ndarray]:
        """``f_i(z)`` for the kernel coordinates ``z`` (a list of ``[P]`` vectors): ``k`` vectors."""
        t = np.multiply(self.s_scaled[0], z[0])
        t += self.s_const
        tmp = np.empty_like(t)
        zz = z[0] * z[0]
        for d in range(1, len(z)):
            np.multiply(self.s_scaled[d], z[d], out=tmp)
            t += tmp
            zz = zz + z[d] * z[d]
        t -= zz * self.half_inv_l2  # = -|z - s|²/2l² <= 0 up to rounding (exp stays finite)
        np.exp(t, out=t)
        out = []
        for i in range(self.k):
            np.multiply(self.alpha[i], t, out=tmp)
            out.append(tmp.sum(axis=0))
        return out

    def accel(self, q: list[np.ndarray], v: list[np.ndarray], u: list[np.ndarray]) -> list[np.ndarray]:
        """``q̈`` for positions ``q``, rates ``v`` (``k`` vectors each) and inputs ``u`` (``d_u`` vectors)."""
        a = self.rkhs([*q, *(vi * self.inv_omega for vi in v), *u])
        for i in range(self.k):
            ai = a[i]
            for j in range(self.k):
                ai -= self.K[i][j] * q[j]
                ai -= self.C[i][j] * v[j]
            if self.has_q2:
                ai -= self.c2[i] * q[i] * q[i] * v[i]
            for m in range(self.d_u):
                ai += self.G[i][m] * u[m]
        return a

    def advance(
        self, q: list[np.ndarray], v: list[np.ndarray], u: list[np.ndarray]
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """One sample period: ``substeps`` semi-implicit Euler steps with ``u`` held; new lists."""
        q, v = list(q), list(v)
        for _ in range(self.substeps):
            a = self.accel(q, v, u)
            v = [v[i] + self.h * a[i] for i in range(self.k)]
            q = [q[i] + self.h * v[i] for i in range(self.k)]
        return q, v

    # ------------------------------------------------------------------ one stored row
    @classmethod
    def from_params(cls, params: dict[str, Any] | str, f_support: Any, f_alpha: Any) -> MechField:
        """The field of one stored row (``B = 1``, float64) from its ``params`` and function columns."""
        p = json.loads(params) if isinstance(params, str) else params
        k, d_u, n = int(p["k"]), int(p["d_u"]), int(p["n_support"])

        def f32(key: str, *shape: int) -> np.ndarray:
            # the generator ran in float32: reading the stored values back as float32 gives exactly its numbers
            return np.asarray(p[key], dtype=np.float32).astype(np.float64).reshape(1, *shape)

        return cls(
            k=k,
            d_u=d_u,
            dt=f32("dt"),
            substeps=int(p["substeps"]),
            omega=f32("omega"),
            stiffness=f32("stiffness", k, k),
            damping=f32("damping", k, k),
            damping_q2=f32("damping_q2", k),
            input_gain=np.asarray(p["input_gain"], dtype=np.float32).astype(np.float64).reshape(1, k, d_u),
            support=np.asarray(f_support, dtype=np.float32).astype(np.float64).reshape(1, n, 2 * k + d_u),
            alpha=np.asarray(f_alpha, dtype=np.float32).astype(np.float64).reshape(1, k, n),
            lengthscale=f32("lengthscale"),
            sigma2=float(p["sigma2"]),
            dtype=np.float64,
        )


def make_stepper(params: dict[str, Any] | str, f_support: Any, f_alpha: Any) -> Stepper:
    """``step(x [P, ≥d_x], u [P, ≥d_u]) -> x_next`` in the row's stored state order (padding kept)."""
    p = json.loads(params) if isinstance(params, str) else params
    field = MechField.from_params(p, f_support, f_alpha)
    k, d_u = field.k, field.d_u
    order = np.asarray(p["order"], dtype=np.int64)
    d_x = 2 * k

    def step(x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        can = np.empty((x.shape[0], d_x))
        can[:, order] = x[:, :d_x]  # stored column j holds canonical coordinate order[j]
        if d_u:
            uu = np.atleast_2d(np.asarray(u, dtype=np.float64))
            us = [np.ascontiguousarray(uu[:, m]) for m in range(d_u)]
        else:
            us = []
        q, v = field.advance([can[:, i].copy() for i in range(k)], [can[:, k + i].copy() for i in range(k)], us)
        new = np.stack([*q, *v], axis=1)
        out = x.copy()
        out[:, :d_x] = new[:, order]
        return out

    return step


@register_simulator("rkhs-mech")
def _make(params: dict[str, Any]) -> Stepper:
    return make_stepper(params, params["f_support"], params["f_alpha"])
