"""Checkpoints: safetensors for tensors, JSON for everything else, written atomically.

Why this format: safetensors cannot execute code on load (pickle can), and a JSON config beside
the weights lets a reader check *before* loading that the weights fit the model it is about to
build. Two layouts share the same two files:

* a **model folder** (``baselines/fm-pre/``, the ``best/`` and final model of a run):
  ``model.safetensors`` + ``config.json``. ``config.json`` records the architecture, the shape of
  every tensor, and the size and sha256 of ``model.safetensors``, so a truncated or swapped file is
  caught with a message that says what was expected.
* a **training checkpoint** (``checkpoints/step-0000100/``): the same two files plus
  ``optimizer.safetensors`` and the trainer's state in ``config.json["train_state"]``. A
  checkpoint folder is built under a temporary name and renamed into place; ``checkpoints/latest``
  (a one-line file, replaced atomically) names the newest complete one. A kill at any moment
  leaves either the previous or the new checkpoint, never a half-written one.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from dynfm.models.transformer import OPTIONAL_KEYS, TransformerConfig

FORMAT = "dynfm-checkpoint"
FORMAT_VERSION = 1
MODEL_FILE = "model.safetensors"
OPTIM_FILE = "optimizer.safetensors"
CONFIG_FILE = "config.json"
_UMASK = os.umask(0)
os.umask(_UMASK)
_FILE_MODE = 0o666 & ~_UMASK  # what open() would give; mkstemp's 0600 would hide released weights


class CheckpointError(ValueError):
    """A checkpoint that is missing, truncated, or does not fit the model; the message says why."""


# ----------------------------------------------------------------------------- atomic primitives


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync it, then ``os.replace`` it in."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, _FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path: Path | str, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def _save_tensors(path: Path, tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> None:
    """safetensors ``save_file`` through a temporary name (it writes in place otherwise)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, tmp, metadata=metadata)
        os.chmod(tmp, _FILE_MODE)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def sha256_file(path: Path | str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ----------------------------------------------------------------------------- model folders


def save_model(
    folder: Path | str,
    state: dict[str, torch.Tensor],
    model_config: dict[str, Any],
    *,
    arch: str = "dyn-transformer",
    dtype: torch.dtype | None = None,
    info: dict[str, Any] | None = None,
) -> Path:
    """Write ``model.safetensors`` then ``config.json`` (last: it vouches for the weights file).

    ``dtype`` (e.g. ``torch.bfloat16``) casts floating tensors for a smaller release file; loading
    casts them back to the model's dtype. ``info`` is free-form provenance (training budget…).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tensors = {k: (v.to(dtype) if dtype is not None and v.is_floating_point() else v) for k, v in state.items()}
    _save_tensors(folder / MODEL_FILE, tensors, {"format": FORMAT, "arch": arch})
    cfg = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "arch": arch,
        "model_config": model_config,
        "tensors": {k: list(v.shape) for k, v in tensors.items()},
        "dtype": str(next(iter(tensors.values())).dtype).replace("torch.", "") if tensors else "float32",
        "weights": {
            "file": MODEL_FILE,
            "bytes": (folder / MODEL_FILE).stat().st_size,
            "sha256": sha256_file(folder / MODEL_FILE),
        },
        "info": info or {},
    }
    atomic_write_text(folder / CONFIG_FILE, json.dumps(cfg, indent=2, sort_keys=True) + "\n")
    return folder


def read_config(folder: Path | str) -> dict[str, Any]:
    """The ``config.json`` of a model folder or checkpoint, checked for the dynfm format."""
    path = Path(folder) / CONFIG_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no checkpoint config here (expected {CONFIG_FILE} beside {MODEL_FILE})")
    try:
        cfg = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: not valid JSON ({exc}); the file is truncated or corrupt") from exc
    if not isinstance(cfg, dict) or cfg.get("format") != FORMAT:
        raise CheckpointError(f"{path}: expected a {FORMAT!r} config, got format {cfg.get('format')!r}")
    if cfg.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {cfg.get('format_version')}, this dynfm reads {FORMAT_VERSION}"
        )
    return cfg


def _load_tensors(path: Path, expect: dict[str, Any] | None = None) -> dict[str, torch.Tensor]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: checkpoint weights file is missing")
    if expect is not None:
        size = path.stat().st_size
        if size != expect.get("bytes"):
            raise CheckpointError(
                f"{path}: {size} bytes, expected {expect.get('bytes')} (per {CONFIG_FILE}); "
                "the file is truncated or was replaced"
            )
        digest = sha256_file(path)
        if digest != expect.get("sha256"):
            raise CheckpointError(f"{path}: sha256 {digest[:12]}…, expected {str(expect.get('sha256'))[:12]}…")
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: not a readable safetensors file ({exc}); it is truncated or corrupt") from exc


def diff_configs(expected: dict[str, Any], found: dict[str, Any]) -> list[str]:
    keys = sorted(set(expected) | set(found))
    return [
        f"{k}: expected {expected.get(k)!r}, checkpoint has {found.get(k)!r}"
        for k in keys
        if expected.get(k) != found.get(k)
    ]


def check_state_matches(model_state: dict[str, torch.Tensor], loaded: dict[str, torch.Tensor], *, where: str) -> None:
    """Refuse a state dict whose tensor names or shapes differ from the model's; list what differs."""
    missing = sorted(set(model_state) - set(loaded))
    unexpected = sorted(set(loaded) - set(model_state))
    shapes = [
        f"{k}: expected {tuple(model_state[k].shape)}, got {tuple(loaded[k].shape)}"
        for k in sorted(set(model_state) & set(loaded))
        if tuple(model_state[k].shape) != tuple(loaded[k].shape)
    ]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"missing tensors {missing[:5]}{' …' if len(missing) > 5 else ''}")
        if unexpected:
            parts.append(f"unexpected tensors {unexpected[:5]}{' …' if len(unexpected) > 5 else ''}")
        if shapes:
            parts.append("shape mismatch " + "; ".join(shapes[:5]))
        raise CheckpointError(f"{where}: weights do not fit the model: " + "; ".join(parts))


def _optional_defaults() -> dict[str, Any]:
    """Defaults of the transformer options an old ``config.json`` may lack."""
    base = TransformerConfig().to_dict()
    return {k: base[k] for k in OPTIONAL_KEYS}


def load_model_state(
    folder: Path | str,
    model: torch.nn.Module,
    *,
    expected_config: dict[str, Any] | None = None,
    arch: str = "dyn-transformer",
) -> dict[str, Any]:
    """Load a model folder's weights into ``model`` after checking config, sizes and shapes.

    Returns the folder's ``config.json``. Nothing is copied into the model unless every check
    passes, so a refused checkpoint leaves the model as it was.
    """
    folder = Path(folder)
    cfg = read_config(folder)
    if cfg.get("arch") != arch:
        raise CheckpointError(f"{folder}: checkpoint is for architecture {cfg.get('arch')!r}, expected {arch!r}")
    saved_config = cfg.get("model_config") or {}
    if arch == "dyn-transformer" and expected_config is not None:
        # A config from before the later options takes their defaults (the first recipe).
        saved_config = {**_optional_defaults(), **saved_config}
    if expected_config is not None and saved_config != expected_config:
        diffs = diff_configs(expected_config, saved_config)
        raise CheckpointError(f"{folder}/{CONFIG_FILE}: model config does not match: " + "; ".join(diffs))
    own = model.state_dict()
    declared = {k: tuple(v) for k, v in (cfg.get("tensors") or {}).items()}
    check_state_matches(own, {k: torch.empty(v) for k, v in declared.items()}, where=f"{folder}/{CONFIG_FILE}")
    tensors = _load_tensors(folder / MODEL_FILE, cfg.get("weights"))
    check_state_matches(own, tensors, where=f"{folder}/{MODEL_FILE}")
    with torch.no_grad():
        for k, v in own.items():
            v.copy_(tensors[k].to(v.dtype))
    return cfg


# ----------------------------------------------------------------------------- optimizer state


def optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Split an optimizer state dict into flat tensors (safetensors) and JSON-able rest."""
    sd = opt.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, st in sd["state"].items():
        for key, val in st.items():
            if isinstance(val, torch.Tensor):
                tensors[f"state.{idx}.{key}"] = val
            else:
                scalars.setdefault(str(idx), {})[key] = val
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def restore_optimizer(opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
    state: dict[int, dict[str, Any]] = {}
    for name, val in tensors.items():
        _, idx, key = name.split(".", 2)
        state.setdefault(int(idx), {})[key] = val
    for idx, rest in (meta.get("scalars") or {}).items():
        state.setdefault(int(idx), {}).update(rest)
    # JSON turned tuples (AdamW's betas) into lists; give them back their type.
    groups = [{k: tuple(v) if k == "betas" else v for k, v in g.items()} for g in meta["param_groups"]]
    own = opt.state_dict()["param_groups"]
    if [len(g["params"]) for g in groups] != [len(g["params"]) for g in own]:
        raise CheckpointError("optimizer state does not fit the model: parameter groups differ")
    opt.load_state_dict({"state": state, "param_groups": groups})


# ----------------------------------------------------------------------------- training checkpoints


def save_checkpoint(
    root: Path | str,
    step: int,
    *,
    model_state: dict[str, torch.Tensor],
    model_config: dict[str, Any],
    optimizer: torch.optim.Optimizer,
    train_state: dict[str, Any],
    keep: int = 2,
) -> Path:
    """Write ``root/step-XXXXXXX/`` under a temporary name, rename it in, then move ``latest``."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step-{step:07d}"
    tmp = Path(tempfile.mkdtemp(prefix=f".step-{step:07d}.", dir=root))
    os.chmod(tmp, 0o777 & ~_UMASK)
    try:
        save_model(tmp, model_state, model_config)
        otensors, ometa = optimizer_tensors(optimizer)
        _save_tensors(tmp / OPTIM_FILE, otensors, {"format": FORMAT})
        cfg = read_config(tmp)
        cfg["step"] = step
        cfg["optimizer"] = {
            **ometa,
            "file": OPTIM_FILE,
            "bytes": (tmp / OPTIM_FILE).stat().st_size,
            "sha256": sha256_file(tmp / OPTIM_FILE),
        }
        cfg["train_state"] = train_state
        atomic_write_text(tmp / CONFIG_FILE, json.dumps(cfg, indent=2, sort_keys=True) + "\n")
        if final.exists():
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_dir(root)
    atomic_write_text(root / "latest", final.name + "\n")
    olds = sorted(p for p in root.glob("step-*") if p.is_dir() and p != final)
    for old in olds[: max(0, len(olds) - (keep - 1))]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def latest_checkpoint(root: Path | str) -> Path | None:
    """The newest complete checkpoint under ``root`` (per ``latest``), or None if there is none."""
    root = Path(root)
    ptr = root / "latest"
    if not ptr.is_file():
        return None
    path = root / ptr.read_text().strip()
    if not (path / CONFIG_FILE).is_file():
        raise CheckpointError(f"{ptr}: names {path.name}, which has no {CONFIG_FILE}")
    return path


def load_checkpoint(
    path: Path | str,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer | None,
    *,
    expected_config: dict[str, Any],
) -> dict[str, Any]:
    """Restore model and optimizer from a training checkpoint; return its ``config.json``."""
    path = Path(path)
    cfg = load_model_state(path, model, expected_config=expected_config)
    if optimizer is not None:
        meta = cfg.get("optimizer")
        if not meta:
            raise CheckpointError(f"{path}/{CONFIG_FILE}: no optimizer state; not a training checkpoint")
        restore_optimizer(optimizer, _load_tensors(path / OPTIM_FILE, meta), meta)
    return cfg
