"""Built-in models by name, and ``--model SPEC`` resolution (docs/design.md, "Model interface").

``get(name, **kw)`` builds a built-in of the catalog (`dynfm.models.catalog`); every one has
``n_params`` (0 for the references, the fitted size for ``lr``/``fnn`` once fitted). ``resolve_factory(spec)`` turns a
``--model`` spec — a built-in name, ``path/to/model.py:ClassName``, ``package.module:ClassName``
or an entry point of group ``dynfm.models`` — into a checked `ResolvedModel` (factory, default
name, built-in or not) without building it; a bad spec is a `ModelSpecError` that says what to
write instead. ``resolve_spec(spec, **kw)`` is that plus the call. This is the one resolver: the
harness (`dynfm.harness.model_spec`) uses it too. Imports are lazy so that
``get("persistence")`` does not pay for torch.
"""

from __future__ import annotations

import functools
import importlib
import importlib.metadata
import importlib.util
import inspect
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from dynfm.models.catalog import BUILTINS, builtin_class

ENTRY_POINT_GROUP = "dynfm.models"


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


PREDICTOR_NEEDS = "a Predictor needs fit(train, val, *, seed) and predict(x_ctx, u_ctx, u_future) -> [B, m, d_x]"


class ModelSpecError(ValueError):
    """A ``--model`` spec that cannot be turned into a Predictor; the message says what to write instead."""


class ModelFileNotFound(ModelSpecError, FileNotFoundError):
    """``path/to/model.py:Class`` names a file that does not exist."""


class ModelImportError(ModelSpecError, ImportError):
    """The module or file a spec names cannot be imported."""


class UnknownModel(ModelSpecError, KeyError):
    """Neither a built-in name nor a ``dynfm.models`` entry point (and no ``:Class``)."""

    __str__ = BaseException.__str__  # the message, not KeyError's repr of it


@dataclass(frozen=True)
class ResolvedModel:
    """A resolved spec: ``factory(**options)`` builds the Predictor; ``name`` is its default name."""

    spec: str
    factory: Callable[..., Any]
    name: str
    builtin: bool = False


def resolve_factory(spec: str) -> ResolvedModel:
    """``--model SPEC`` -> how to build it, checked without building anything.

    A built-in name gives ``get`` bound to that name (its module is imported when it is built);
    ``file.py:Class``, ``pkg.mod:Class`` or an entry point gives the class (or factory) itself,
    which must be callable and, if a class, have ``fit`` and ``predict``. Every bad spec is a
    `ModelSpecError` (also a `FileNotFoundError`, `ImportError` or `KeyError` where it is one).
    """
    resolved = _locate(spec)
    if not resolved.builtin:
        _check_factory(resolved.factory, resolved.spec)
    return resolved


def resolve_spec(spec: str, **kw: Any) -> Any:
    """``--model SPEC`` -> a Predictor instance: built-in, ``file.py:Class``, ``pkg.mod:Class``, entry point.

    `resolve_factory` and a call with the options ``kw``; a module attribute that already is a
    Predictor instance is returned as it is (then ``kw`` must be empty).
    """
    resolved = _locate(spec)
    spec, obj = resolved.spec, resolved.factory
    if resolved.builtin:
        return obj(**kw)
    if inspect.isclass(obj) or (callable(obj) and not hasattr(obj, "predict")):
        _check_factory(obj, spec)
        obj = _instantiate(obj, kw, f"--model {spec}")
    elif kw:
        raise ModelSpecError(f"--model {spec}: is an instance, options {sorted(kw)} cannot be applied")
    return _check_predictor(obj, spec)


def _locate(spec: str) -> ResolvedModel:
    """The object a spec names (not checked yet), its default name and whether it is built-in."""
    spec = spec.strip()
    if not spec:
        raise ModelSpecError(
            "--model is empty: give a built-in name, path/to/model.py:ClassName or package.module:ClassName"
        )
    if spec in BUILTINS:
        return ResolvedModel(spec, functools.partial(get, spec), spec, builtin=True)
    target, sep, attr = spec.rpartition(":")
    if not sep:
        if _is_path(spec) or Path(spec).is_file():
            raise ModelSpecError(f"--model {spec}: a file needs the class to use: write {spec}:ClassName")
        return _entry_point(spec)
    if not attr.isidentifier():
        raise ModelSpecError(f"--model {spec}: {attr!r} after ':' is not a class name")
    if _is_path(target):
        path = Path(target)
        if not path.is_file():
            raise ModelFileNotFound(f"--model {spec}: file {path} not found")
        module, where = _load_file(path), str(path)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as exc:
            raise ModelImportError(f"--model {spec}: cannot import module {target!r}: {exc}") from exc
        where = f"module {target}"
    if not hasattr(module, attr):
        defined = sorted(
            n
            for n, v in vars(module).items()
            if inspect.isclass(v) and not n.startswith("_") and getattr(v, "__module__", None) == module.__name__
        )
        raise ModelSpecError(
            f"--model {spec}: {where} has no {attr!r}; it defines: {', '.join(defined) or 'no classes'} "
            f"(AttributeError: module has no attribute {attr!r})"
        )
    obj = getattr(module, attr)
    return ResolvedModel(spec, obj, _model_name(obj, attr.lower()))


def _is_path(target: str) -> bool:
    return target.endswith(".py") or "/" in target or "\\" in target


def _entry_point(spec: str) -> ResolvedModel:
    eps = list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
    for ep in eps:
        if ep.name == spec:
            obj = ep.load()
            return ResolvedModel(spec, obj, _model_name(obj, spec.lower()))
    known = sorted({*BUILTINS, *(ep.name for ep in eps)})
    raise UnknownModel(
        f"--model {spec}: not a built-in model or a `{ENTRY_POINT_GROUP}` entry point (known: {', '.join(known)}); "
        "for your own class write path/to/model.py:ClassName or package.module:ClassName"
    )


def _load_file(path: Path) -> Any:
    """Import ``path`` once per process, under a name derived from its absolute path."""
    modname = "dynfm_user_" + "".join(ch if ch.isalnum() else "_" for ch in str(path.resolve()))
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise ModelImportError(f"{path}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module  # so that dataclasses, pickling and spawn find it
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[modname]
        raise ModelImportError(f"{path}: importing the model file failed: {type(exc).__name__}: {exc}") from exc
    return module


def _model_name(obj: Any, fallback: str) -> str:
    """``obj.name`` when it is a plain string (not a property), else ``fallback``."""
    name = getattr(obj, "name", None)
    if isinstance(name, str) and name and not isinstance(getattr(type(obj), "name", None), property):
        return name
    return fallback


def _check_factory(obj: Any, spec: str) -> None:
    if not callable(obj):
        raise ModelSpecError(f"--model {spec}: {obj!r} is not a class or factory")
    if inspect.isclass(obj):
        missing = [m for m in ("fit", "predict") if not callable(getattr(obj, m, None))]
        if missing:
            raise ModelSpecError(
                f"--model {spec}: class {obj.__name__} has no {' and no '.join(missing)} method; {PREDICTOR_NEEDS}"
            )


def _check_predictor(obj: Any, spec: str) -> Any:
    missing = [m for m in ("fit", "predict") if not callable(getattr(obj, m, None))]
    if missing:
        raise ValueError(f"{spec}: {type(obj).__name__} has no {' or '.join(missing)}; {PREDICTOR_NEEDS}")
    if not isinstance(getattr(obj, "name", None), str):
        try:
            obj.name = spec
        except AttributeError:  # pragma: no cover - slotted user classes
            pass
    return obj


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
