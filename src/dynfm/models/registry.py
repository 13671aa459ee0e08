"""Built-in models by name, and ``--model SPEC`` resolution (DESIGN.md, "Model interface").

``get(name, **kw)`` builds one of the eight built-ins; every one has ``n_params`` (0 for the
references, the fitted size for ``lr``/``fnn`` once fitted). ``resolve_spec(spec, **kw)`` also
accepts ``path/to/model.py:ClassName``, ``package.module:ClassName`` and entry points of group
``dynfm.models``. Imports are lazy so that ``get("persistence")`` does not pay for torch.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import inspect
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

# name -> (module, class). The harness's BUILTINS tuple lists the same eight names.
BUILTINS: dict[str, tuple[str, str]] = {
    "lr": ("dynfm.models.linear", "LinearRegression"),
    "fnn": ("dynfm.models.fnn", "FNN"),
    "st": ("dynfm.models.foundation", "SmallTransformer"),
    "fm-pre": ("dynfm.models.foundation", "FMPretrained"),
    "fm-ft": ("dynfm.models.foundation", "FMFinetuned"),
    "persistence": ("dynfm.models.reference", "Persistence"),
    "parrot": ("dynfm.models.reference", "Parrot"),
    "oracle": ("dynfm.models.reference", "Oracle"),
}
ENTRY_POINT_GROUP = "dynfm.models"


def names() -> list[str]:
    return list(BUILTINS)


def builtin_class(name: str) -> type:
    if name not in BUILTINS:
        raise KeyError(f"unknown model {name!r}; built-in models: {', '.join(BUILTINS)}")
    mod, cls = BUILTINS[name]
    return getattr(importlib.import_module(mod), cls)


def _instantiate(factory: Callable[..., Any], kw: dict[str, Any], what: str) -> Any:
    """Call ``factory(**kw)``; an unknown keyword is an error that lists the accepted ones."""
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        sig = None
    if sig is not None and not any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        accepted = [n for n, p in sig.parameters.items() if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        unknown = sorted(set(kw) - set(accepted))
        if unknown:
            raise ValueError(f"{what}: unknown option(s) {unknown}; accepted: {accepted}")
    return factory(**kw)


def get(name: str, **kw: Any) -> Any:
    """A built-in ``Predictor`` by name, with constructor options ``kw`` (see baselines/<name>/)."""
    return _instantiate(builtin_class(name), kw, f"model {name!r}")


def _check_predictor(obj: Any, spec: str) -> Any:
    missing = [m for m in ("fit", "predict") if not callable(getattr(obj, m, None))]
    if missing:
        raise ValueError(
            f"{spec}: {type(obj).__name__} has no {' or '.join(missing)}; a Predictor needs "
            "fit(train, val, *, seed) and predict(x_ctx, u_ctx, u_future) -> [B, m, d_x]"
        )
    if not isinstance(getattr(obj, "name", None), str):
        try:
            obj.name = spec
        except AttributeError:  # pragma: no cover - slotted user classes
            pass
    return obj


def _load_file(path: Path) -> Any:
    modname = "dynfm_user_" + "".join(ch if ch.isalnum() else "_" for ch in str(path.resolve()))
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise ValueError(f"{path}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[modname]
        raise
    return module


def resolve_spec(spec: str, **kw: Any) -> Any:
    """``--model SPEC`` -> a Predictor instance: built-in, ``file.py:Class``, ``pkg.mod:Class``, entry point."""
    spec = spec.strip()
    if spec in BUILTINS:
        return get(spec, **kw)
    target, sep, attr = spec.rpartition(":")
    if sep and attr.isidentifier() and target:
        if target.endswith(".py") or "/" in target or "\\" in target:
            path = Path(target)
            if not path.is_file():
                raise FileNotFoundError(f"--model {spec}: file {path} not found")
            module = _load_file(path)
        else:
            module = importlib.import_module(target)
        if not hasattr(module, attr):
            raise ValueError(f"--model {spec}: {target} has no attribute {attr!r}")
        obj = getattr(module, attr)
    else:
        eps = [ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == spec]
        if not eps:
            known = sorted({*BUILTINS, *(ep.name for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))})
            raise KeyError(
                f"--model {spec}: not a built-in model or a {ENTRY_POINT_GROUP!r} entry point (known: "
                f"{', '.join(known)}); for your own class write path/to/model.py:ClassName or package.module:ClassName"
            )
        obj = eps[0].load()
    if inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict")):
        obj = _instantiate(obj, kw, f"--model {spec}")
    elif kw:
        raise ValueError(f"--model {spec}: is an instance, options {sorted(kw)} cannot be applied")
    return _check_predictor(obj, spec)


def from_config(path: str | Path, **overrides: Any) -> Any:
    """Build the model a ``baselines/<name>/config.yaml`` describes (``model:`` + ``options:``)."""
    path = Path(path)
    cfg = yaml.safe_load(path.read_text()) or {}
    if not isinstance(cfg, dict) or "model" not in cfg:
        raise ValueError(f"{path}: expected a mapping with 'model' (a built-in name) and 'options'")
    options = cfg.get("options") or {}
    if not isinstance(options, dict):
        raise ValueError(f"{path}: 'options' must be a mapping of constructor options")
    return get(str(cfg["model"]), **{**options, **overrides})
