"""The simulator registry: a factory per ``params["kind"]`` that returns a one-step `Stepper`.

Its own module so that a simulator module (`dynfm.systems.rkhs`, ...) can register itself without
importing the package that lists the simulators (`dynfm.systems`), which would be a cycle.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

Stepper = Callable[[np.ndarray, np.ndarray], np.ndarray]
FACTORIES: dict[str, Callable[[dict[str, Any]], Stepper]] = {}


def register_simulator(kind: str) -> Callable:
    """Decorator: ``@register_simulator("cartpole") def make(params) -> Stepper``."""

    def deco(fn: Callable[[dict[str, Any]], Stepper]) -> Callable[[dict[str, Any]], Stepper]:
        FACTORIES[kind] = fn
        return fn

    return deco
