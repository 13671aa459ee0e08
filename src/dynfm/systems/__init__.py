"""The dynamics: every system dynfm simulates, and a registry from a trajectory's stored ``params``
to the simulator that produced it (what the oracle model and the tests evaluate).

A simulator module registers a factory under its ``params["kind"]``; the factory returns a
``Stepper`` that advances a batch of states one sample time: ``step(x [B, d_x], u [B, d_u])``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

Stepper = Callable[[np.ndarray, np.ndarray], np.ndarray]
_FACTORIES: dict[str, Callable[[dict[str, Any]], Stepper]] = {}


def register_simulator(kind: str) -> Callable:
    """Decorator: ``@register_simulator("cartpole") def make(params) -> Stepper``."""

    def deco(fn: Callable[[dict[str, Any]], Stepper]) -> Callable[[dict[str, Any]], Stepper]:
        _FACTORIES[kind] = fn
        return fn

    return deco


def _load_builtin() -> None:
    # Imported for their registration side effect; kept lazy so `import dynfm` stays light.
    from dynfm.systems import mech, rkhs  # noqa: F401

    try:
        from dynfm.systems import cartpole  # noqa: F401
    except ImportError:  # pragma: no cover - while a system module is being added
        pass


def has_simulator(params: dict[str, Any] | str) -> bool:
    p = json.loads(params) if isinstance(params, str) else params
    _load_builtin()
    return p.get("kind") in _FACTORIES


def simulator_from_params(params: dict[str, Any] | str, **extra: Any) -> Stepper:
    """The one-step simulator of a trajectory, from its ``params`` column (dict or JSON string).

    ``extra`` carries per-trajectory arrays that live outside ``params`` (the RKHS function's
    ``f_support`` and ``f_alpha`` columns).
    """
    p = json.loads(params) if isinstance(params, str) else dict(params)
    _load_builtin()
    kind = p.get("kind")
    if kind not in _FACTORIES:
        raise KeyError(f"no simulator for params kind {kind!r}; known: {sorted(_FACTORIES)}")
    p.update(extra)
    return _FACTORIES[kind](p)
