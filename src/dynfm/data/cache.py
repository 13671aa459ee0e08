"""Where data lives: the cache root ``$DYNFM_HOME`` (default ``~/.cache/dynfm``) and the mirror."""

from __future__ import annotations

import os
from pathlib import Path


def home() -> Path:
    """The cache root; created on first use."""
    root = Path(os.environ.get("DYNFM_HOME") or Path.home() / ".cache" / "dynfm").expanduser()
    root.mkdir(parents=True, exist_ok=True)
    return root


def mirror(explicit: str | os.PathLike | None = None) -> Path | None:
    """The local mirror of upstream files (``--mirror`` beats ``$DYNFM_MIRROR``), or None."""
    value = explicit if explicit is not None else os.environ.get("DYNFM_MIRROR")
    return Path(value).expanduser() if value else None


def dataset_dir(dataset_id: str, version: str, preset: str | None = None) -> Path:
    """The built dataset folder: ``<home>/datasets/<id>/<version>[+<preset>]``."""
    name = version if not preset else f"{version}+{preset}"
    return home() / "datasets" / dataset_id / name
