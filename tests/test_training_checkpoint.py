"""Checkpoints: bit-identical round trip, atomic layout, and refusal of every mismatch."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from dynfm.fileio import sha256_file
from dynfm.networks import model_folder as ckpt
from dynfm.networks.transformer import DynTransformer, TransformerConfig
from dynfm.training import checkpoint as train_ckpt

TINY = TransformerConfig(d_model=16, n_layers=2, n_heads=2, d_ff=32)


def _trained_opt(model: torch.nn.Module) -> torch.optim.AdamW:
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    for _ in range(2):
        loss = model(torch.randn(2, 8, TINY.d_in)).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return opt


def test_save_load_is_bit_identical(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = DynTransformer(TINY)
    opt = _trained_opt(model)
    path = train_ckpt.save_checkpoint(
        tmp_path,
        7,
        model_state=model.state_dict(),
        model_config=TINY.to_dict(),
        optimizer=opt,
        train_state={"note": "x"},
    )
    assert path.name == "step-0000007" and train_ckpt.latest_checkpoint(tmp_path) == path
    torch.manual_seed(1)
    other = DynTransformer(TINY)
    other_opt = torch.optim.AdamW(other.parameters(), lr=1e-3)
    meta = train_ckpt.load_checkpoint(path, other, other_opt, expected_config=TINY.to_dict())
    assert meta["step"] == 7 and meta["train_state"] == {"note": "x"}
    for (k, a), (_, b) in zip(model.state_dict().items(), other.state_dict().items(), strict=True):
        assert torch.equal(a, b), k
    sa, sb = opt.state_dict(), other_opt.state_dict()
    assert sa["param_groups"] == sb["param_groups"]
    for idx in sa["state"]:
        for key, val in sa["state"][idx].items():
            assert torch.equal(val, sb["state"][idx][key]), (idx, key)
    # and the same forward output, exactly
    feats = torch.randn(1, 5, TINY.d_in)
    with torch.no_grad():
        assert torch.equal(model(feats), other(feats))


def test_checkpoints_are_atomic_and_pruned(tmp_path: Path) -> None:
    model = DynTransformer(TINY)
    opt = torch.optim.AdamW(model.parameters())
    for step in (1, 2, 3):
        train_ckpt.save_checkpoint(
            tmp_path,
            step,
            model_state=model.state_dict(),
            model_config=TINY.to_dict(),
            optimizer=opt,
            train_state={},
            keep=2,
        )
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["step-0000002", "step-0000003"]
    assert (tmp_path / "latest").read_text().strip() == "step-0000003"
    assert not list(tmp_path.rglob("*.tmp")) and not list(tmp_path.glob(".step-*"))


def test_release_folder_in_bf16_loads_into_fp32(tmp_path: Path) -> None:
    model = DynTransformer(TINY)
    ckpt.save_model(tmp_path, model.state_dict(), TINY.to_dict(), dtype=torch.bfloat16)
    assert json.loads((tmp_path / "config.json").read_text())["dtype"] == "bfloat16"
    other = DynTransformer(TINY)
    ckpt.load_model_state(tmp_path, other, expected_config=TINY.to_dict())
    for k, v in model.state_dict().items():
        assert torch.equal(other.state_dict()[k], v.to(torch.bfloat16).float()), k


def test_refuses_a_mismatching_config(tmp_path: Path) -> None:
    ckpt.save_model(tmp_path, DynTransformer(TINY).state_dict(), TINY.to_dict())
    bigger = TransformerConfig(d_model=16, n_layers=3, n_heads=2, d_ff=32)
    with pytest.raises(ckpt.CheckpointError, match="n_layers: expected 3, checkpoint has 2"):
        ckpt.load_model_state(tmp_path, DynTransformer(bigger), expected_config=bigger.to_dict())


def test_refuses_mismatching_tensor_shapes(tmp_path: Path) -> None:
    ckpt.save_model(tmp_path, DynTransformer(TINY).state_dict(), TINY.to_dict())
    wide = TransformerConfig(d_model=16, n_layers=2, n_heads=2, d_ff=48)
    with pytest.raises(ckpt.CheckpointError, match=r"shape mismatch .*fc.weight: expected \(48, 16\), got \(32, 16\)"):
        ckpt.load_model_state(tmp_path, DynTransformer(wide))  # config check skipped: shapes still refused
    model = DynTransformer(TINY)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    state = dict(DynTransformer(TINY).state_dict())
    state.pop("ln_f.bias")
    ckpt.save_model(tmp_path / "b", state, TINY.to_dict())
    with pytest.raises(ckpt.CheckpointError, match=r"missing tensors \['ln_f.bias'\]"):
        ckpt.load_model_state(tmp_path / "b", model, expected_config=TINY.to_dict())
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())  # untouched on refusal


def test_refuses_a_truncated_weights_file(tmp_path: Path) -> None:
    ckpt.save_model(tmp_path, DynTransformer(TINY).state_dict(), TINY.to_dict())
    f = tmp_path / "model.safetensors"
    full = f.stat().st_size
    f.write_bytes(f.read_bytes()[: full // 2])
    with pytest.raises(ckpt.CheckpointError, match=f"bytes, expected {full}.*truncated"):
        ckpt.load_model_state(tmp_path, DynTransformer(TINY))
    # a truncated file whose config was rewritten to match still fails in safetensors' parser
    cfg = json.loads((tmp_path / "config.json").read_text())
    cfg["weights"].update(bytes=f.stat().st_size, sha256=sha256_file(f))
    (tmp_path / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ckpt.CheckpointError, match="not a readable safetensors file"):
        ckpt.load_model_state(tmp_path, DynTransformer(TINY))


def test_refuses_a_bad_or_missing_config(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="config.json"):
        ckpt.read_config(tmp_path)
    (tmp_path / "config.json").write_text('{"format": "dynfm-checkpoint", "format_')
    with pytest.raises(ckpt.CheckpointError, match="not valid JSON"):
        ckpt.read_config(tmp_path)
    (tmp_path / "config.json").write_text('{"format": "something-else"}')
    with pytest.raises(ckpt.CheckpointError, match="expected a 'dynfm-checkpoint' config"):
        ckpt.read_config(tmp_path)
