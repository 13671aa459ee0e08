"""Models: the `Predictor` interface, the foundation transformer and the built-in baselines.

``dynfm.models.get(name, **kw)`` returns one of ``lr``, ``fnn``, ``st``, ``fm-pre``, ``fm-ft``,
``persistence``, ``parrot``, ``oracle``; ``resolve_spec`` also takes ``file.py:Class``,
``package.module:Class`` and ``dynfm.models`` entry points.
"""

from dynfm.models.base import Predictor, check_predict_inputs
from dynfm.models.registry import BUILTINS, from_config, get, names, resolve_spec

__all__ = ["BUILTINS", "Predictor", "check_predict_inputs", "from_config", "get", "names", "resolve_spec"]
