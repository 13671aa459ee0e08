"""Model folders: a network's weights (safetensors) and its JSON config, written atomically.

Why this format: safetensors cannot execute code on load (pickle can), and a JSON config beside
the weights lets a reader check *before* loading that the weights fit the model it is about to
build. A **model folder** (``baselines/fm-pre/``, the ``best/`` and final model of a training
run) holds ``model.safetensors`` + ``config.json``; ``config.json`` records the architecture,
the shape of every tensor, and the size and sha256 of ``model.safetensors``, so a truncated or
swapped file is caught with a message that says what was expected. A training checkpoint
(`dynfm.training.checkpoint`) is a model folder plus the optimizer's state.

This module sits beside the network (`dynfm.networks.transformer`) and below the trainer and the
predictors, because all of them read model folders: the trainer to resume and to warm-start,
``dynfm train`` to release, the ``fm-*`` predictors to load released weights
(`load_pretrained`, `default_checkpoint_dir`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from dynfm.fileio import atomic_path, atomic_write_text, sha256_file
from dynfm.networks.transformer import OPTIONAL_KEYS, DynTransformer, TransformerConfig

FORMAT = "dynfm-checkpoint"
FORMAT_VERSION = 1
MODEL_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
FM_PRE_ENV = "DYNFM_FM_PRE"
# released pretrained weights -> the environment variable that points elsewhere
RELEASE_ENV = {
    "fm-pre": FM_PRE_ENV,  # the second recipe's weights (baselines/fm-pre)
    "fm-pre-r1": "DYNFM_FM_PRE_R1",  # the first recipe's (baselines/fm-pre-r1)
    "fm-pre-control": "DYNFM_FM_PRE_CONTROL",
    "fm-pre-mech": "DYNFM_FM_PRE_MECH",
}
# the checkout's baselines/ folder, where `dynfm train pretrain --release` puts released weights
BASELINES = Path(__file__).resolve().parents[3] / "baselines"


class CheckpointError(ValueError):
    """A checkpoint that is missing, truncated, or does not fit the model; the message says why."""


def save_tensors(path: Path, tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> None:
    """safetensors ``save_file`` through a temporary name (it writes in place otherwise)."""
    with atomic_path(path) as tmp:
        save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp), metadata=metadata)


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
    save_tensors(folder / MODEL_FILE, tensors, {"format": FORMAT, "arch": arch})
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


def load_tensors(path: Path, expect: dict[str, Any] | None = None) -> dict[str, torch.Tensor]:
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
    tensors = load_tensors(folder / MODEL_FILE, cfg.get("weights"))
    check_state_matches(own, tensors, where=f"{folder}/{MODEL_FILE}")
    with torch.no_grad():
        for k, v in own.items():
            v.copy_(tensors[k].to(v.dtype))
    return cfg


def default_checkpoint_dir(release: str = "fm-pre") -> Path:
    """Where a released model's weights are: ``$DYNFM_FM_PRE[_R1|_CONTROL|_MECH]``, else ``baselines/<release>``."""
    if release not in RELEASE_ENV:
        raise KeyError(f"unknown released checkpoint {release!r}; known: {', '.join(RELEASE_ENV)}")
    env = os.environ.get(RELEASE_ENV[release])
    if env:
        return Path(env)
    return BASELINES / release


def load_pretrained(
    checkpoint: str | os.PathLike | None = None, release: str = "fm-pre"
) -> tuple[DynTransformer, dict[str, Any]]:
    """A released pretrained model (default ``fm-pre``); a clear error if its files are missing or bad."""
    folder = Path(checkpoint) if checkpoint is not None else default_checkpoint_dir(release)
    if folder.is_file():  # a path to model.safetensors: its folder holds config.json
        folder = folder.parent
    if not (folder / CONFIG_FILE).is_file() or not (folder / MODEL_FILE).is_file():
        raise FileNotFoundError(
            f"{release}: no pretrained checkpoint in {folder} (expected {MODEL_FILE} and {CONFIG_FILE}). "
            f"Create one with `dynfm train pretrain --out {folder}`, or point checkpoint= / "
            f"${RELEASE_ENV.get(release, FM_PRE_ENV)} at a folder that has them; {release} never runs with "
            "random weights."
        )
    meta = read_config(folder)
    cfg = TransformerConfig.from_dict(meta.get("model_config") or {})
    model = DynTransformer(cfg)
    load_model_state(folder, model, expected_config=cfg.to_dict())
    return model, meta
