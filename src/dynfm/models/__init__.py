"""Models: the `Predictor` interface, the built-in predictors and their catalog.

``dynfm.models.get(name, **kw)`` returns a built-in of the catalog (``names()``, from
`dynfm.models.catalog`); ``resolve_spec`` also takes ``file.py:Class``, ``package.module:Class``
and ``dynfm.models`` entry points. The transformer predictors here run the trainer
(`dynfm.training`) on the network of `dynfm.networks`.
"""

from dynfm.models.base import Predictor, check_predict_inputs
from dynfm.models.catalog import BUILTINS, names
from dynfm.models.registry import from_config, get, resolve_spec

__all__ = ["BUILTINS", "Predictor", "check_predict_inputs", "from_config", "get", "names", "resolve_spec"]
