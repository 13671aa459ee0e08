"""The dynamics: every system dynfm simulates, and a registry from a trajectory's stored ``params``
to the simulator that produced it (what the oracle model and the tests evaluate).

A simulator module registers a factory under its ``params["kind"]``; the factory returns a
``Stepper`` that advances a batch of states one sample time: ``step(x [B, d_x], u [B, d_u])``.
"""

from __future__ import annotations

import json
from typing import Any

# the simulator modules, imported for their registration (numpy only: light)
from dynfm.systems import cartpole, mech, rkhs  # noqa: F401
from dynfm.systems.base import FACTORIES, Stepper, register_simulator

__all__ = ["Stepper", "has_simulator", "register_simulator", "simulator_from_params"]


def has_simulator(params: dict[str, Any] | str) -> bool:
    """Whether a trajectory's ``params`` name a simulator dynfm has (the oracle applies only then)."""
    p = json.loads(params) if isinstance(params, str) else params
    return p.get("kind") in FACTORIES


def simulator_from_params(params: dict[str, Any] | str, **extra: Any) -> Stepper:
    """The one-step simulator of a trajectory, from its ``params`` column (dict or JSON string).

    ``extra`` carries per-trajectory arrays that live outside ``params`` (the RKHS function's
    ``f_support`` and ``f_alpha`` columns).
    """
    p = json.loads(params) if isinstance(params, str) else dict(params)
    kind = p.get("kind")
    if kind not in FACTORIES:
        raise KeyError(f"no simulator for params kind {kind!r}; known: {sorted(FACTORIES)}")
    p.update(extra)
    return FACTORIES[kind](p)
