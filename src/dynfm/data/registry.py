"""Dataset ids and versions, backed by the definition folders ``datasets/<id>/``.

A definition folder holds the card (``README.md`` with a Hugging Face YAML header), the current
``config.yaml`` and one ``vN/manifest.json`` per published version. A published version never
changes: to rebuild an older version, its generator config is taken from its own manifest, not
from the current ``config.yaml``.
"""

from __future__ import annotations

import copy
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from dynfm.data.trajectory import DataError

# the C-accelerated safe loader where libyaml is present (same semantics as yaml.safe_load)
_SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
SPEC_RE = re.compile(r"^(?P<id>[a-z0-9][a-z0-9-]*)(@(?P<version>v[0-9]+))?$")
REQUIRED_FIELDS = ("id", "version", "builder", "schema", "splits", "seed")


def definitions_root() -> Path:
    """``$DYNFM_DATASETS``, else the ``datasets/`` folder of the source checkout."""
    env = os.environ.get("DYNFM_DATASETS")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "datasets").is_dir() and (parent / "pyproject.toml").exists():
            return parent / "datasets"
    raise FileNotFoundError(
        "dataset definitions not found: set DYNFM_DATASETS to the `datasets/` folder of a dynfm checkout"
    )


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


_YAML_CACHE: dict[Path, tuple[tuple[int, int], dict[str, Any]]] = {}


def load_yaml(path: Path) -> dict[str, Any]:
    """``yaml.safe_load`` of a mapping, cached by (mtime, size): a recordings config lists every
    upstream file and takes a second to parse, and the harness resolves datasets many times."""
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError as exc:
        raise FileNotFoundError(f"{path}: not found") from exc
    key = (st.st_mtime_ns, st.st_size)
    hit = _YAML_CACHE.get(path)
    if hit and hit[0] == key:
        return copy.deepcopy(hit[1])
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_SafeLoader)
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: invalid YAML ({exc})") from exc
    if not isinstance(data, dict):
        raise DataError(f"{path}: expected a mapping at the top level")
    _YAML_CACHE[path] = (key, data)
    return copy.deepcopy(data)


def card_header(path: Path) -> dict[str, Any]:
    """The YAML front matter of a dataset card (between the first two ``---`` lines)."""
    if not path.exists():
        return {}
    text = path.read_text(encoding="utf-8")
    if not text.startswith("---"):
        return {}
    end = text.find("\n---", 3)
    return yaml.safe_load(text[3:end]) or {} if end > 0 else {}


@dataclass
class DatasetDef:
    id: str
    version: str
    folder: Path
    config: dict[str, Any]

    @property
    def spec(self) -> str:
        return f"{self.id}@{self.version}"

    @property
    def published_manifest(self) -> Path:
        return self.folder / self.version / "manifest.json"

    @property
    def presets(self) -> list[str]:
        return sorted(self.config.get("presets") or {})

    def resolved_config(self, preset: str | None = None) -> dict[str, Any]:
        cfg = {k: v for k, v in self.config.items() if k != "presets"}
        if preset:
            presets = self.config.get("presets") or {}
            if preset not in presets:
                raise KeyError(f"{self.spec}: unknown preset {preset!r}; available: {sorted(presets) or 'none'}")
            cfg = deep_merge(cfg, presets[preset])
            cfg["preset"] = preset
        return cfg


def parse_spec(spec: str) -> tuple[str, str | None]:
    m = SPEC_RE.match(spec.strip())
    if not m:
        raise KeyError(f"invalid dataset id {spec!r}: expected NAME or NAME@vN, e.g. cartpole-random-pink@v1")
    return m.group("id"), m.group("version")


def list_datasets() -> list[DatasetDef]:
    root = definitions_root()
    return [resolve(p.name) for p in sorted(root.iterdir()) if (p / "config.yaml").exists()]


def resolve(spec: str) -> DatasetDef:
    """``NAME`` (latest) or ``NAME@vN`` → its definition; unknown ids and versions are refused."""
    name, version = parse_spec(spec)
    root = definitions_root()
    folder = root / name
    cfg_path = folder / "config.yaml"
    if not cfg_path.exists():
        known = sorted(p.name for p in root.iterdir() if (p / "config.yaml").exists())
        raise KeyError(f"unknown dataset {name!r}; known: {', '.join(known)}")
    cfg = load_yaml(cfg_path)
    missing = [k for k in REQUIRED_FIELDS if k not in cfg]
    if missing:
        raise DataError(f"{cfg_path}: missing field(s) {missing}")
    if cfg["id"] != name:
        raise DataError(f"{cfg_path}: field 'id' is {cfg['id']!r} but the folder is {name!r}")
    current = str(cfg["version"])
    if version is None or version == current:
        return DatasetDef(id=name, version=current, folder=folder, config=cfg)
    old = folder / version / "manifest.json"
    if not old.exists():
        versions = sorted({current, *(p.name for p in folder.glob("v*") if (p / "manifest.json").exists())})
        raise KeyError(f"{name}: unknown version {version!r}; published: {', '.join(versions)}")
    from dynfm.data.manifest import Manifest

    published = Manifest.load(old).data
    cfg_old = dict(published["generator"]["config"])
    if published.get("upstream"):  # stored once, at the top level of the manifest
        cfg_old["upstream"] = published["upstream"]
    return DatasetDef(id=name, version=version, folder=folder, config=cfg_old)
