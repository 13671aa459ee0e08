"""Training checkpoints: a model folder plus the optimizer's state, built under a temporary name.

A **training checkpoint** (``checkpoints/step-0000100/``) is a model folder
(`dynfm.networks.model_folder`: ``model.safetensors`` + ``config.json``) plus
``optimizer.safetensors`` and the trainer's state in ``config.json["train_state"]``. A checkpoint
folder is built under a temporary name and renamed into place; ``checkpoints/latest`` (a one-line
file, replaced atomically) names the newest complete one. A kill at any moment leaves either the
previous or the new checkpoint, never a half-written one.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import torch

from dynfm.fileio import atomic_write_text, fsync_dir, make_temp_dir, sha256_file
from dynfm.networks.model_folder import (
    CONFIG_FILE,
    FORMAT,
    CheckpointError,
    load_model_state,
    load_tensors,
    read_config,
    save_model,
    save_tensors,
)

OPTIM_FILE = "optimizer.safetensors"
EMA_DIR = "ema"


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
    ema_state: dict[str, torch.Tensor] | None = None,
) -> Path:
    """Write ``root/step-XXXXXXX/`` under a temporary name, rename it in, then move ``latest``.

    ``ema_state`` (the weights' moving average, ``TrainConfig.ema_decay``) goes into ``ema/``, a
    model folder of its own, so a resumed run continues the same average.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step-{step:07d}"
    tmp = make_temp_dir(root, f".step-{step:07d}")
    try:
        save_model(tmp, model_state, model_config)
        if ema_state is not None:
            save_model(tmp / EMA_DIR, ema_state, model_config)
        otensors, ometa = optimizer_tensors(optimizer)
        save_tensors(tmp / OPTIM_FILE, otensors, {"format": FORMAT})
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
    fsync_dir(root)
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
        restore_optimizer(optimizer, load_tensors(path / OPTIM_FILE, meta), meta)
    return cfg
