"""Model-spec resolution: what ``--model`` names, turned into something that builds a Predictor.

A spec is a built-in name (``lr``, ``fm-pre``, ...), ``path/to/model.py:ClassName``,
``package.module:ClassName`` or the name of a ``dynfm.models`` entry point. `resolve_model`
checks it before any run starts — a file without ``:Class``, a missing class, a class without
``fit``/``predict`` is a `ModelSpecError` that says what to write instead — so that the user fixes
the spec instead of reading a matrix of identical failures. The resulting `ModelSpec` knows the
model's default name and submission kind, whether it runs zero-shot, and which of the protocol's
``budgets`` options its constructor takes (`ModelSpec.budget`, `filter_kwargs`).

It is its own module because it is the one part of the harness that imports user code; the runner
(`dynfm.harness.runner`) and the engines only use the `ModelSpec` it returns.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import inspect
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dynfm.harness.protocol import Protocol

BUILTINS = ("lr", "fnn", "st", "fm-pre", "fm-ft", "persistence", "parrot", "oracle")
# Default submission kind of the built-in models; user models say it themselves (attribute
# ``kind``) or on the command line (``--kind``).
BUILTIN_KINDS = {
    "lr": "from-scratch",
    "fnn": "from-scratch",
    "st": "from-scratch",
    "fm-pre": "zero-shot",
    "fm-ft": "fine-tuned",
    "persistence": "reference",
    "parrot": "reference",
    "oracle": "reference",
}
BUILTIN_PRETRAINING = {"fm-pre": ["rkhs-pretrain"], "fm-ft": ["rkhs-pretrain"]}


class ModelSpecError(ValueError):
    """A ``--model`` spec that cannot be turned into a Predictor; says what to write instead."""


@dataclass
class ModelSpec:
    """A resolved ``--model``: how to build the predictor, its default name and kind."""

    spec: str
    name: str
    kind: str
    factory: Callable[..., Any] = field(repr=False)
    builtin: bool = False
    zero_shot_attr: bool | None = None
    pretraining_data: list[str] | None = None

    def build(self, budget: dict[str, Any]) -> Any:
        """Instantiate with the protocol's budget, keeping only kwargs the constructor accepts."""
        return self.factory(**filter_kwargs(self.factory, budget, builtin=self.builtin))

    def signature_target(self) -> Any:
        """The class whose constructor takes the options (the built-in class for a built-in name)."""
        if self.builtin:
            try:
                from dynfm.models.registry import builtin_class

                return builtin_class(self.spec)
            except (ImportError, KeyError, AttributeError):
                return None
        return self.factory

    def budget(self, protocol: Protocol, name: str, device: str | None = None) -> dict[str, Any]:
        """The protocol's options for this model (+ ``device``), checked before any run starts.

        A built-in model gets exactly its entry of ``budgets`` and an option it does not take is
        an error naming the field; another model's options are filtered to what it accepts (the
        ``"*"`` entry is generic). ``device`` goes only to constructors that take it.
        """
        key = self.name if self.builtin else name
        opts = protocol.budget(key)
        target = self.signature_target()
        try:
            sig = inspect.signature(target) if target is not None else None
        except (TypeError, ValueError):
            sig = None
        var_kw = sig is None or any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values())
        if self.builtin and sig is not None and not var_kw:
            unknown = sorted(set(opts) - set(sig.parameters))
            if unknown:
                raise ValueError(
                    f"{protocol.path}: field 'budgets.{key}': {self.spec} takes no option(s) {unknown}; "
                    f"it takes {sorted(n for n in sig.parameters if n != 'self')}"
                )
        if device:
            if sig is not None and (var_kw or "device" in sig.parameters):
                opts["device"] = device
        return opts

    def zero_shot(self, kind: str) -> bool:
        """Runs at fraction 0: zero-shot submissions and references, unless the class says otherwise."""
        if self.zero_shot_attr is not None:
            return bool(self.zero_shot_attr)
        return kind in ("zero-shot", "reference")


def filter_kwargs(factory: Callable[..., Any], kwargs: dict[str, Any], *, builtin: bool = False) -> dict[str, Any]:
    """The kwargs a constructor takes: all of them if it has ``**kwargs`` (or is a built-in getter)."""
    if builtin or not kwargs:
        return dict(kwargs)
    try:
        sig = inspect.signature(factory)
    except (TypeError, ValueError):
        return dict(kwargs)
    if any(p.kind == p.VAR_KEYWORD for p in sig.parameters.values()):
        return dict(kwargs)
    return {k: v for k, v in kwargs.items() if k in sig.parameters}


def _check_class(obj: Any, spec: str) -> None:
    if not callable(obj):
        raise ModelSpecError(f"--model {spec}: {obj!r} is not a class or factory")
    if inspect.isclass(obj):
        missing = [m for m in ("fit", "predict") if not callable(getattr(obj, m, None))]
        if missing:
            raise ModelSpecError(
                f"--model {spec}: class {obj.__name__} has no {' and no '.join(missing)} method; a Predictor "
                "needs fit(train, val, *, seed) and predict(x_ctx, u_ctx, u_future) -> [B, m, d_x]"
            )


def _load_file_module(path: Path) -> Any:
    mod_name = "dynfm_submission_" + "".join(ch if ch.isalnum() else "_" for ch in str(path.resolve()))
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    if spec is None or spec.loader is None:
        raise ModelSpecError(f"{path}: cannot be imported as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module  # so that dataclasses, pickling and spawn find it
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[mod_name]
        raise ModelSpecError(f"{path}: importing the model file failed: {type(exc).__name__}: {exc}") from exc
    return module


def _attr(module: Any, cls_name: str, where: str, spec: str) -> Any:
    if not hasattr(module, cls_name):
        classes = sorted(
            n
            for n, v in vars(module).items()
            if inspect.isclass(v) and not n.startswith("_") and getattr(v, "__module__", None) == module.__name__
        )
        raise ModelSpecError(
            f"--model {spec}: {where} has no {cls_name!r}; it defines: {', '.join(classes) or 'no classes'}"
        )
    return getattr(module, cls_name)


def _model_name(obj: Any, fallback: str) -> str:
    name = getattr(obj, "name", None)
    if isinstance(name, str) and name and not isinstance(getattr(type(obj), "name", None), property):
        return name
    return fallback


def resolve_model(spec: str) -> ModelSpec:
    """``--model`` → `ModelSpec`: a built-in, ``file.py:Class``, ``package.module:Class`` or an entry point.

    Errors are raised here, before any run starts: a file without ``:Class``, a missing class,
    a class without ``predict`` — so that the user fixes the spec instead of reading a matrix of
    identical failures.
    """
    spec = spec.strip()
    if not spec:
        raise ModelSpecError(
            "--model is empty: give a built-in name, path/to/model.py:ClassName or package.module:ClassName"
        )
    if spec in BUILTINS:
        from dynfm import models as _models

        get = getattr(_models, "get", None)
        if get is None:
            raise ModelSpecError(f"--model {spec}: dynfm.models.get is not available in this installation")
        cls: Any = None
        try:  # import the model's module (torch, ...) here, once: forked runs then share it
            from dynfm.models.registry import builtin_class

            cls = builtin_class(spec)
        except (ImportError, AttributeError, KeyError):
            pass
        zs = getattr(cls, "zero_shot", None)
        pre = getattr(cls, "pretraining_data", None) or BUILTIN_PRETRAINING.get(spec)
        return ModelSpec(
            spec=spec,
            name=spec,
            kind=BUILTIN_KINDS[spec],
            factory=lambda **kw: get(spec, **kw),
            builtin=True,
            zero_shot_attr=zs if isinstance(zs, bool) else None,
            pretraining_data=list(pre) if pre else None,
        )
    path_part, sep, cls_name = spec.rpartition(":")
    if not sep:
        if spec.endswith(".py") or os.sep in spec or Path(spec).exists():
            raise ModelSpecError(f"--model {spec}: a file needs the class to use: write {spec}:ClassName")
        return _resolve_entry_point(spec)
    if not cls_name.isidentifier():
        raise ModelSpecError(f"--model {spec}: {cls_name!r} after ':' is not a class name")
    if path_part.endswith(".py") or os.sep in path_part:
        path = Path(path_part)
        if not path.exists():
            raise ModelSpecError(f"--model {spec}: file {path} not found")
        obj = _attr(_load_file_module(path), cls_name, str(path), spec)
    else:
        try:
            module = importlib.import_module(path_part)
        except ImportError as exc:
            raise ModelSpecError(f"--model {spec}: cannot import module {path_part!r}: {exc}") from exc
        obj = _attr(module, cls_name, f"module {path_part}", spec)
    _check_class(obj, spec)
    return _spec_from_obj(spec, obj, cls_name)


def _resolve_entry_point(spec: str) -> ModelSpec:
    eps = importlib.metadata.entry_points(group="dynfm.models")
    for ep in eps:
        if ep.name == spec:
            obj = ep.load()
            _check_class(obj, spec)
            return _spec_from_obj(spec, obj, spec)
    known = sorted({*BUILTINS, *(ep.name for ep in eps)})
    raise ModelSpecError(
        f"--model {spec}: not a built-in model or a `dynfm.models` entry point (known: {', '.join(known)}); "
        "for your own class write path/to/model.py:ClassName or package.module:ClassName"
    )


def _spec_from_obj(spec: str, obj: Any, fallback: str) -> ModelSpec:
    kind = getattr(obj, "kind", None)
    if kind not in BUILTIN_KINDS.values():
        kind = "from-scratch"
    zs = getattr(obj, "zero_shot", None)
    pre = getattr(obj, "pretraining_data", None)
    if isinstance(pre, str):
        pre = [pre]
    return ModelSpec(
        spec=spec,
        name=_model_name(obj, fallback.lower()),
        kind=kind,
        factory=obj,
        zero_shot_attr=zs if isinstance(zs, bool) else None,
        pretraining_data=list(pre) if isinstance(pre, (list, tuple)) else None,
    )
