"""The cart-pole of Barto, Sutton & Anderson (1983) as in Gymnasium's ``CartPole``.

State ``[x, x_dot, theta, theta_dot]``: cart position (m) and velocity, pole angle from upright
(rad, positive when the pole leans towards +x) and its rate. Action: horizontal force on the cart
(N). The pole is a uniform rod of half-length ``l`` (moment of inertia ``m_pole l² / 3`` about its
centre), which is where the ``4/3`` of the Gymnasium formulas comes from.

Two things differ from Gymnasium on purpose, because a dataset needs them:

- the integrator is fixed-step RK4 with a pinned number of substeps per sample time (Gymnasium
  uses one explicit-Euler step); ``dt`` and ``substeps`` are part of a dataset version;
- optional *viscous* friction, ``-b_cart * x_dot`` on the cart and a torque ``-b_pole *
  theta_dot`` at the pivot, so randomized datasets can include damping. With both zero the model
  is exactly the frictionless Barto/Gymnasium model and its energy is conserved.

There is no episode termination and no track limit: a simulator must be defined everywhere.

Every function is vectorized over a batch; physical parameters may be scalars or arrays of
shape ``[B]`` (one value per trajectory), which is how the randomized builder simulates 24,000
different cart-poles in one pass.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from dynfm.systems.base import Stepper, register_simulator

# Gymnasium CartPole-v1 defaults.
DEFAULTS: dict[str, float] = {
    "m_cart": 1.0,
    "m_pole": 0.1,
    "l": 0.5,
    "g": 9.8,
    "b_cart": 0.0,
    "b_pole": 0.0,
    "force_max": 10.0,
    "dt": 0.02,
    "substeps": 4,
}
PHYSICAL = ("m_cart", "m_pole", "l", "g", "b_cart", "b_pole")
STATE_NAMES = ("x", "x_dot", "theta", "theta_dot")


@dataclass
class CartPoleParams:
    """Physical parameters; each a float or an array ``[B]`` broadcast against the batch."""

    m_cart: Any = DEFAULTS["m_cart"]
    m_pole: Any = DEFAULTS["m_pole"]
    l: Any = DEFAULTS["l"]
    g: Any = DEFAULTS["g"]
    b_cart: Any = 0.0
    b_pole: Any = 0.0

    @classmethod
    def from_mapping(cls, p: Mapping[str, Any]) -> CartPoleParams:
        """Parameters by name; missing ones take the Gymnasium defaults."""
        return cls(**{k: np.asarray(p.get(k, DEFAULTS[k]), dtype=np.float64) for k in PHYSICAL})


def derivatives(x: np.ndarray, force: np.ndarray, p: CartPoleParams) -> np.ndarray:
    """``dx/dt`` for states ``x [B, 4]`` and force ``[B]`` (Barto eqs. with viscous friction).

    With ``b_cart = b_pole = 0`` these are Gymnasium's expressions verbatim::

        temp     = (F + m_p l θ̇² sin θ) / (m_c + m_p)
        θ̈        = (g sin θ − cos θ · temp) / (l (4/3 − m_p cos² θ / (m_c + m_p)))
        ẍ        = temp − m_p l θ̈ cos θ / (m_c + m_p)
    """
    xd = x[:, 1]
    th = x[:, 2]
    thd = x[:, 3]
    sin = np.sin(th)
    cos = np.cos(th)
    total = p.m_cart + p.m_pole
    pml = p.m_pole * p.l
    temp = (force - p.b_cart * xd + pml * thd * thd * sin) / total
    thacc = (p.g * sin - cos * temp - p.b_pole * thd / pml) / (p.l * (4.0 / 3.0 - p.m_pole * cos * cos / total))
    xacc = temp - pml * thacc * cos / total
    return np.stack([xd, xacc, thd, thacc], axis=1)


def rk4_step(x: np.ndarray, force: np.ndarray, p: CartPoleParams, dt: float, substeps: int) -> np.ndarray:
    """One sample time ``dt`` as ``substeps`` classical RK4 steps, force held constant (ZOH)."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = derivatives(x, force, p)
        k2 = derivatives(x + 0.5 * h * k1, force, p)
        k3 = derivatives(x + 0.5 * h * k2, force, p)
        k4 = derivatives(x + h * k3, force, p)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def simulate(
    x0: np.ndarray, u: np.ndarray, p: CartPoleParams, dt: float, substeps: int
) -> np.ndarray:
    """States ``[B, L, 4]`` from ``x0 [B, 4]`` under forces ``u [B, L]`` (``u[:, L-1]`` unused).

    ``x[:, k+1] = step(x[:, k], u[:, k])``: the dataset convention that the action at step k
    drives the transition to step k+1. Integrated in float64.
    """
    b, n = u.shape
    out = np.empty((b, n, 4), dtype=np.float64)
    x = np.asarray(x0, dtype=np.float64)
    out[:, 0] = x
    for k in range(n - 1):
        x = rk4_step(x, u[:, k], p, dt, substeps)
        out[:, k + 1] = x
    return out


def energy(x: np.ndarray, p: CartPoleParams) -> np.ndarray:
    """Total mechanical energy (J) of states ``[..., 4]``; conserved when friction and force are 0.

    Pole centre of mass at ``(x + l sin θ, l cos θ)``; ``T = ½(m_c+m_p)ẋ² + m_p l ẋ θ̇ cos θ +
    ½ (4/3) m_p l² θ̇²``, ``V = m_p g l cos θ``.
    """
    xd, th, thd = x[..., 1], x[..., 2], x[..., 3]
    total = p.m_cart + p.m_pole
    kin = 0.5 * total * xd**2 + p.m_pole * p.l * xd * thd * np.cos(th) + 0.5 * (4.0 / 3.0) * p.m_pole * p.l**2 * thd**2
    return kin + p.m_pole * p.g * p.l * np.cos(th)


@register_simulator("cartpole")
def make_stepper(params: Mapping[str, Any]) -> Stepper:
    """``step(x [B, 4], u [B, 1]) -> x_next`` for a trajectory's ``params`` (kind ``cartpole``).

    ``params`` holds the physical parameters by name plus ``dt`` and ``substeps``; the force is
    used as given (a dataset's clipping happened before it was stored).
    """
    if params.get("kind", "cartpole") != "cartpole":
        raise ValueError(f"cartpole simulator: params kind is {params.get('kind')!r}, not 'cartpole'")
    p = CartPoleParams.from_mapping(params)
    dt = float(params.get("dt", DEFAULTS["dt"]))
    substeps = int(params.get("substeps", DEFAULTS["substeps"]))
    if dt <= 0 or substeps < 1:
        raise ValueError(f"cartpole simulator: need dt > 0 and substeps >= 1, got dt={dt}, substeps={substeps}")

    def step(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        force = np.asarray(u, dtype=np.float64).reshape(x.shape[0], -1)[:, 0]
        return rk4_step(x, force, p, dt, substeps)

    return step
