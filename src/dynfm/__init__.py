"""dynfm: datasets and a benchmark suite for foundation models of dynamical systems.

``dynfm.load_dataset("cartpole-random-pink@v1", split="train")`` returns a `TrajectorySet`;
``dynfm.models.get("lr")`` a built-in `Predictor`. See README.md and docs/ARCHITECTURE.md.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from dynfm.version import __version__

__all__ = ["TrajectorySet", "load_dataset", "__version__"]

if TYPE_CHECKING:
    from dynfm.data.trajectory import TrajectorySet


def load_dataset(*args: Any, **kwargs: Any):
    """See `dynfm.data.api.load_dataset`."""
    # local: dynfm.data.api pulls pyarrow; `import dynfm` (and every submodule's import of it) stays light
    from dynfm.data.api import load_dataset as _load

    return _load(*args, **kwargs)


def __getattr__(name: str) -> Any:
    """``dynfm.models``, ``dynfm.TrajectorySet``…, imported on first use (pyarrow, torch are heavy)."""
    if name in ("models", "data", "systems", "harness", "leaderboard", "training"):
        return importlib.import_module(f"dynfm.{name}")
    if name == "TrajectorySet":
        from dynfm.data.trajectory import TrajectorySet  # local: numpy, only on first use of the name

        return TrajectorySet
    raise AttributeError(name)
