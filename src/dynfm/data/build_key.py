"""The build key: what decides the bytes of a build, written as ``build.key`` in a built folder.

A built folder is reused only while its ``build.key`` matches `build_key`:
the resolved config (upstream files and preset included), the dynfm version, the versions of
numpy, scipy and pyarrow, and the sha256 of the source of every dynfm module the build runs
(the pipeline, the builder and what they import). Keying on the folder name alone
(``<id>/<version>+<preset>``) let a code change go unnoticed: the ``small`` presets of the
recorded datasets were built before the manifest stopped repeating ``upstream`` inside
``generator.config``, kept being served from the cache, and results recorded on them named
manifests that no fresh build reproduces. A cached manifest equal to the published one is the
published version by definition and is always served (its key is refreshed).

`dynfm.data.build` writes the key after a build and compares it (`key_digest`) before serving a
cached folder.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.metadata
import importlib.util
import json
from pathlib import Path
from typing import Any

from dynfm.data.builders import get_builder
from dynfm.fileio import atomic_write_text
from dynfm.version import __version__

BUILD_KEY = "build.key"
# The modules of the pipeline itself; the builder's module (and what it imports) is added per builder.
PIPELINE_MODULES = ("dynfm.data.build", "dynfm.data.builders")
# Third-party packages whose version may change the bytes (Parquet writer, floating point, filters).
BYTE_LIBRARIES = ("numpy", "pyarrow", "scipy")


def _module_file(name: str) -> Path | None:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    return Path(spec.origin) if spec and spec.origin and spec.origin.endswith(".py") else None


def _dynfm_imports(path: Path, package: str) -> set[str]:
    """Every ``dynfm.*`` module a source file imports, lazy imports inside functions included."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("dynfm")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import: resolve against the importing package
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            if not base.startswith("dynfm"):
                continue
            out.add(base)
            for a in node.names:  # `from dynfm.data import parquet` imports a module
                if _module_file(f"{base}.{a.name}") is not None:
                    out.add(f"{base}.{a.name}")
    return out


def builder_modules(name: str) -> tuple[str, ...]:
    """The dynfm modules that define a builder class and its bases (a rig subclasses `recordings`)."""
    cls = type(get_builder(name))
    return tuple(sorted({c.__module__ for c in cls.__mro__ if c.__module__.startswith("dynfm")}))


@functools.cache
def code_digest(roots: tuple[str, ...]) -> tuple[str, tuple[str, ...]]:
    """sha256 over the source of every dynfm module a build with this builder runs; and their names.

    The closure of imports (found by parsing the source, so imports inside functions count) from
    the pipeline and the builder's module. Cached per process: the code does not change under a
    running build.
    """
    todo, seen, files = [*PIPELINE_MODULES, *roots], set(), {}
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        path = _module_file(name)
        if path is None:
            continue
        files[name] = path
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        todo += sorted(_dynfm_imports(path, pkg) - seen)
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name].read_bytes() + b"\0")
    return h.hexdigest(), tuple(sorted(files))


def _library_versions() -> dict[str, str]:
    out = {}
    for lib in BYTE_LIBRARIES:
        try:
            out[lib] = importlib.metadata.version(lib)
        except importlib.metadata.PackageNotFoundError:
            out[lib] = "absent"
    return out


def build_key(cfg: dict[str, Any]) -> dict[str, Any]:
    """Everything that decides the bytes of a build (see the module docstring), as a JSON object."""
    digest, modules = code_digest(builder_modules(cfg["builder"]))
    return {
        "config_sha256": hashlib.sha256(json.dumps(cfg, sort_keys=True, default=str).encode()).hexdigest(),
        "dynfm_version": __version__,
        "libraries": _library_versions(),
        "code_sha256": digest,
        "code_modules": list(modules),
    }


def key_digest(key: dict[str, Any]) -> str:
    """sha256 of a key; two keys are the same build when their digests are equal."""
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def read_key(folder: Path) -> dict[str, Any] | None:
    """The ``build.key`` of a built folder, or None when it is missing or unreadable."""
    try:
        data = json.loads((folder / BUILD_KEY).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_key(folder: Path, key: dict[str, Any]) -> None:
    """Write ``build.key`` into a built folder (atomically)."""
    atomic_write_text(folder / BUILD_KEY, json.dumps(key, sort_keys=True, indent=1) + "\n")


def stale_reason(old: dict[str, Any] | None, new: dict[str, Any]) -> str:
    """Which part of the key changed, in words (for the rebuild message)."""
    if old is None:
        return "it has no build.key (built by an older dynfm)"
    what = [k.replace("_sha256", "").replace("_", " ") for k in new if k != "code_modules" and old.get(k) != new[k]]
    return "changed: " + (", ".join(what) or "the key format")
