"""The training loop: exact resume after a kill, refusals, schedule, early stopping, curves, DDP, CLI."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from dynfm.networks import model_folder as ckpt
from dynfm.networks.transformer import DynTransformer, TransformerConfig
from dynfm.training import checkpoint as train_ckpt
from dynfm.training.config import TrainConfig, lr_at
from dynfm.training.step import TrainingData, sample_batch
from dynfm.training.synthetic import damped_oscillators
from dynfm.training.trainer import train

TINY = TransformerConfig(d_model=16, n_layers=2, n_heads=2, d_ff=32)


@pytest.fixture(scope="module")
def data():
    return damped_oscillators(48, 32, d_x=4, mixed_dims=True, seed=0), damped_oscillators(8, 32, d_x=4, seed=1)


def _cfg(**kw) -> TrainConfig:
    base = dict(
        steps=6,
        batch_size=8,
        lr=3e-3,
        warmup_steps=2,
        seq_len=32,
        ctx_min=8,
        ctx_max=24,
        val_every=3,
        ckpt_every=2,
        log_every=1,
        precision="fp32",
        augment_scale=(0.5, 2.0),
        augment_shift=(-1.0, 1.0),
    )
    return TrainConfig(**{**base, **kw})


def _model(seed: int = 0) -> DynTransformer:
    torch.manual_seed(seed)
    return DynTransformer(TINY)


class Killed(Exception):
    pass


def test_resume_after_kill_continues_from_the_same_step_exactly(tmp_path: Path, data) -> None:
    tr, va = data
    straight = _model()
    train(straight, tr, va, _cfg(restore_best=False), out_dir=tmp_path / "a", log=None)

    def kill_at_3(step: int) -> None:
        if step == 3:
            raise Killed

    interrupted = _model()
    with pytest.raises(Killed):
        train(interrupted, tr, va, _cfg(restore_best=False), out_dir=tmp_path / "b", log=None, on_step=kill_at_3)
    assert train_ckpt.latest_checkpoint(tmp_path / "b" / "checkpoints").name == "step-0000002"
    resumed = _model(seed=99)  # different init: everything must come from the checkpoint
    logs: list[str] = []
    res = train(resumed, tr, va, _cfg(restore_best=False), out_dir=tmp_path / "b", log=logs.append)
    assert any("resumed" in s and "at step 2" in s for s in logs)
    assert res.steps == 6
    for (k, a), (_, b) in zip(straight.state_dict().items(), resumed.state_dict().items(), strict=True):
        assert torch.equal(a, b), k
    steps = [r["step"] for r in res.history if "train_loss" in r]
    assert steps == [1, 2, 3, 4, 5, 6]  # the log after the kill was rebuilt from the checkpoint
    csv_rows = (tmp_path / "b" / "loss.csv").read_text().strip().splitlines()
    assert csv_rows[0].startswith("step,lr,train_loss,val_loss")
    assert (tmp_path / "b" / "loss.png").stat().st_size > 1000
    # the final model folder loads
    ckpt.load_model_state(tmp_path / "b", _model(), expected_config=TINY.to_dict())


def test_ema_weights_are_the_moving_average_and_resume_exactly(tmp_path: Path, data) -> None:
    tr, va = data
    cfg = _cfg(restore_best=False, ema_decay=0.5)
    # the average by hand: the same run without it, weights read after every step
    plain, seen = _model(), []
    train(plain, tr, va, _cfg(restore_best=False), log=None, on_step=lambda s: seen.append(
        {k: v.detach().clone() for k, v in plain.state_dict().items()}))
    avg = {k: v.detach().clone() for k, v in _model().state_dict().items()}
    for t, w in enumerate(seen, start=1):
        d = min(0.5, (1 + t) / (10 + t))
        for k in avg:
            avg[k] = d * avg[k] + (1 - d) * w[k]
    straight = _model()
    res = train(straight, tr, va, cfg, out_dir=tmp_path / "a", log=None)
    assert res.steps == 6
    for k, v in straight.state_dict().items():
        assert torch.allclose(v, avg[k], atol=1e-6), k
    assert not all(torch.equal(v, seen[-1][k]) for k, v in straight.state_dict().items())
    assert (tmp_path / "a" / "checkpoints" / "step-0000006" / train_ckpt.EMA_DIR / "model.safetensors").is_file()

    def kill_at_3(step: int) -> None:
        if step == 3:
            raise Killed

    with pytest.raises(Killed):
        train(_model(), tr, va, cfg, out_dir=tmp_path / "b", log=None, on_step=kill_at_3)
    resumed = _model(seed=99)
    train(resumed, tr, va, cfg, out_dir=tmp_path / "b", log=None)
    for (k, a), (_, b) in zip(straight.state_dict().items(), resumed.state_dict().items(), strict=True):
        assert torch.equal(a, b), k


def test_ema_decay_out_of_range_names_the_field() -> None:
    for bad in (0.0, 1.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="ema_decay"):
            _cfg(ema_decay=bad)


def test_resume_refuses_a_different_config(tmp_path: Path, data) -> None:
    tr, va = data
    train(_model(), tr, va, _cfg(steps=2), out_dir=tmp_path, log=None)
    with pytest.raises(ckpt.CheckpointError, match=r"lr \(checkpoint 0.003, now 0.01\)"):
        train(_model(), tr, va, _cfg(steps=4, lr=1e-2), out_dir=tmp_path, log=None)
    other = TransformerConfig(d_model=16, n_layers=3, n_heads=2, d_ff=32)
    with pytest.raises(ckpt.CheckpointError, match="n_layers"):
        train(DynTransformer(other), tr, va, _cfg(steps=4), out_dir=tmp_path, log=None)


def test_schedule_warmup_then_cosine() -> None:
    cfg = TrainConfig(lr=1.0, warmup_steps=10, min_lr_ratio=0.1)
    assert lr_at(0, cfg, 110) == pytest.approx(0.1)
    assert lr_at(9, cfg, 110) == pytest.approx(1.0)
    assert lr_at(60, cfg, 110) == pytest.approx(0.55)
    assert lr_at(110, cfg, 110) == pytest.approx(0.1)


def test_batches_are_a_function_of_the_step_and_augmentation_is_affine(data) -> None:
    tr, _ = data
    d = TrainingData(tr, 8, 2, "t")
    plain = TrainConfig(batch_size=16, seq_len=32, seed=4)
    aug = TrainConfig(batch_size=16, seq_len=32, seed=4, augment_scale=(2.0, 2.0), augment_shift=(1.0, 1.0))
    a, b = sample_batch(d, 5, plain), sample_batch(d, 5, plain)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["x"], sample_batch(d, 6, plain)["x"])
    c = sample_batch(d, 5, aug)
    valid = torch.arange(4)[None, None] < a["d_x"][:, None, None]
    assert torch.allclose(c["x"][valid.expand_as(c["x"])], (2 * a["x"] + 1)[valid.expand_as(a["x"])])
    assert torch.all(c["x"][~valid.expand_as(c["x"])] == 0)  # padded dims stay exactly zero
    noisy = sample_batch(d, 5, TrainConfig(batch_size=16, seq_len=32, seed=4, state_noise=0.1))
    assert noisy["noise"].std().item() == pytest.approx(0.1, rel=0.2)


def test_early_stopping_restores_the_best_weights(tmp_path: Path, data) -> None:
    tr, va = data
    model = _model()
    res = train(
        model,
        tr,
        va,
        _cfg(steps=200, lr=0.3, warmup_steps=1, val_every=1, patience=2, ckpt_every=1000),
        out_dir=tmp_path,
        log=None,
    )
    assert res.stopped_early and res.steps < 200
    best = _model(seed=5)
    ckpt.load_model_state(tmp_path / "best", best)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), best.state_dict().values(), strict=True))


def test_training_reduces_the_loss() -> None:
    from dynfm.data.trajectory import TrajectorySet

    t = np.arange(32) * 0.1
    rng = np.random.default_rng(0)
    phase, amp = rng.uniform(0, 6.28, (64, 1)), rng.uniform(0.5, 2, (64, 1))
    tr = TrajectorySet.from_arrays(np.stack([amp * np.sin(2 * t + phase), 2 * amp * np.cos(2 * t + phase)], -1))
    res = train(_model(), tr, None, _cfg(steps=80, batch_size=16, augment_scale=None, augment_shift=None), log=None)
    losses = [r["train_loss"] for r in res.history if "train_loss" in r]
    assert np.mean(losses[-10:]) < 0.85 * np.mean(losses[:10]), (losses[:10], losses[-10:])


def test_bad_training_data_is_refused(data) -> None:
    tr, va = data
    wide = damped_oscillators(4, 32, d_x=10, seed=0)
    with pytest.raises(ValueError, match="exceed the model maxima"):
        train(_model(), wide, None, _cfg(), log=None)
    with pytest.raises(ValueError, match="empty"):
        train(_model(), tr.subset([]), None, _cfg(), log=None)
    with pytest.raises(ValueError, match="precision"):
        TrainConfig(precision="fp8")


# ----------------------------------------------------------------------------- DDP on two CPU processes


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ddp_data():
    # One state dimension for all rows: each rank's loss is then a mean over equally many
    # elements, so averaging the two ranks' gradients is exactly the full batch's gradient.
    return damped_oscillators(48, 32, d_x=4, seed=0), damped_oscillators(8, 32, d_x=4, seed=1)


def _ddp_worker(rank: int, world: int, port: int, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    torch.set_num_threads(1)
    dist.init_process_group("gloo", rank=rank, world_size=world)
    try:
        tr, va = _ddp_data()
        model = _model()
        train(model, tr, va, _cfg(steps=3, ckpt_every=3), out_dir=out, log=None)
        torch.save({k: v.clone() for k, v in model.state_dict().items()}, f"{out}/rank{rank}.pt")
    finally:
        dist.destroy_process_group()


def test_two_process_ddp_on_cpu_matches_one_process(tmp_path: Path) -> None:
    port = _free_port()
    mp.start_processes(_ddp_worker, args=(2, port, str(tmp_path)), nprocs=2, join=True, start_method="spawn")
    r0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    r1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    assert all(torch.equal(r0[k], r1[k]) for k in r0)  # replicas stay in sync
    tr, va = _ddp_data()
    single = _model()
    train(single, tr, va, _cfg(steps=3, ckpt_every=3), log=None)
    for k, v in single.state_dict().items():  # two half-batches == one full batch
        assert torch.allclose(r0[k], v, atol=1e-5), k
    assert ckpt.read_config(tmp_path)["info"]["world_size"] == 2


# ----------------------------------------------------------------------------- command line


def test_cli_pretrain_then_finetune(tmp_path: Path, capsys) -> None:
    from dynfm.cli import main

    rc = main(
        [
            "train",
            "pretrain",
            "--synthetic",
            "32",
            "--model",
            "st-200k",
            "--out",
            str(tmp_path / "pre"),
            "--steps",
            "2",
            "--batch-size",
            "4",
            "--val-every",
            "2",
            "--ckpt-every",
            "2",
            "--precision",
            "fp32",
            "--release",
            str(tmp_path / "rel"),
            "--release-dtype",
            "bf16",
        ]
    )
    assert rc == 0
    cfg = ckpt.read_config(tmp_path / "rel")
    assert cfg["dtype"] == "bfloat16" and cfg["info"]["steps"] == 2 and cfg["info"]["mode"] == "pretrain"
    assert (tmp_path / "rel" / "loss.csv").is_file()
    rc = main(
        [
            "train",
            "finetune",
            "--checkpoint",
            str(tmp_path / "rel"),
            "--synthetic",
            "32",
            "--out",
            str(tmp_path / "ft"),
            "--steps",
            "2",
            "--batch-size",
            "4",
            "--precision",
            "fp32",
        ]
    )
    assert rc == 0
    assert ckpt.read_config(tmp_path / "ft")["info"]["mode"] == "finetune"
    rc = main(
        [
            "train",
            "finetune",
            "--checkpoint",
            str(tmp_path / "missing"),
            "--synthetic",
            "8",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    assert rc == 2 and "no pretrained checkpoint" in capsys.readouterr().err
    np.testing.assert_equal((tmp_path / "ft" / "model.safetensors").is_file(), True)


def test_cli_run_killed_with_sigkill_resumes_bit_identically(tmp_path: Path) -> None:
    """A real kill (SIGKILL, no clean-up) in the middle of `dynfm train pretrain`, then a rerun."""
    import subprocess
    import sys

    from dynfm.cli import main

    args = [
        "train",
        "pretrain",
        "--synthetic",
        "24",
        "--model",
        "st-200k",
        "--steps",
        "7",
        "--batch-size",
        "4",
        "--ckpt-every",
        "2",
        "--log-every",
        "1",
        "--val-every",
        "3",
        "--precision",
        "fp32",
        "--threads",
        "1",
    ]
    env = {**os.environ, "DYNFM_FAULT_KILL_AT_STEP": "5", "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    proc = subprocess.run(
        [sys.executable, "-m", "dynfm.cli", *args, "--out", str(tmp_path / "killed")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == -9, proc.stderr[-2000:]
    assert (tmp_path / "killed" / "checkpoints" / "latest").read_text().strip() == "step-0000004"
    assert not (tmp_path / "killed" / "model.safetensors").exists()
    threads = torch.get_num_threads()
    try:
        assert main([*args, "--out", str(tmp_path / "killed")]) == 0
        assert main([*args, "--out", str(tmp_path / "straight")]) == 0
    finally:
        torch.set_num_threads(threads)
    from safetensors.torch import load_file

    a = load_file(str(tmp_path / "killed" / "model.safetensors"))
    b = load_file(str(tmp_path / "straight" / "model.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    rows = (tmp_path / "killed" / "loss.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:] if r.split(",")[2]] == [str(i) for i in range(1, 8)]


def test_bf16_autocast_training_step_matches_fp32(data) -> None:
    tr, _ = data
    d = TrainingData(tr, 8, 2, "t")
    cfg = _cfg()
    batch = sample_batch(d, 0, cfg)
    from dynfm.training.step import training_loss

    model = _model()
    lf = training_loss(model, batch, cfg, autocast=False).detach()
    lb = training_loss(model, batch, cfg, autocast=True)
    lb.backward()
    assert torch.isfinite(lb) and abs(lb.item() - lf.item()) < 0.05 * lf.item()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.parameters())


def test_cli_pretrain_init_from_continues_the_weights_and_records_the_lineage(tmp_path: Path, capsys) -> None:
    from dynfm.cli import main
    from dynfm.networks.model_folder import load_pretrained

    base = ["train", "pretrain", "--synthetic", "32", "--model", "st-200k", "--batch-size", "4", "--precision", "fp32"]
    assert main([*base, "--out", str(tmp_path / "a"), "--steps", "2", "--val-every", "2"]) == 0
    stage1, _ = load_pretrained(tmp_path / "a")
    # zero steps of stage 2 beyond the first: the weights it starts from are stage 1's exactly
    args = [*base, "--init-from", str(tmp_path / "a"), "--steps", "1", "--lr", "1e-12", "--warmup-steps", "1"]
    assert main([*args, "--out", str(tmp_path / "b"), "--val-every", "1"]) == 0
    stage2, meta = load_pretrained(tmp_path / "b")
    for k, v in stage1.state_dict().items():
        torch.testing.assert_close(stage2.state_dict()[k], v, atol=1e-6, rtol=0)
    info = meta["info"]
    assert info["init_from"] == str(tmp_path / "a") and info["init_from_info"]["steps"] == 2
    assert info["init_from_info"]["cpu_seconds"] > 0 and info["cpu_seconds"] > 0
    capsys.readouterr()
    # the card block is generated from what the checkpoint records, both stages and their sum
    from dynfm.training.card import BEGIN, END, render

    text = render(tmp_path / "b")
    assert "| 1 | `synthetic-oscillators` | 2 | 512 |" in text and "| 2 | `synthetic-oscillators` | 1 | 256 |" in text
    assert "| **all** | | **3** | **768** |" in text and f"sha256 `{meta['weights']['sha256']}`" in text
    card = tmp_path / "README.md"
    card.write_text(f"# card\n{BEGIN}\n{END}\nmore\n")
    assert main(["train", "card", str(tmp_path / "b"), "--readme", str(card)]) == 0
    assert text.strip() in card.read_text() and card.read_text().endswith(f"{END}\nmore\n")
    capsys.readouterr()
    # a different architecture is refused with a message naming the option
    other = [*base[:5], "fm-3.4m", *base[6:]]
    assert main([*other, "--init-from", str(tmp_path / "a"), "--out", str(tmp_path / "c")]) == 2
    assert "--init-from" in capsys.readouterr().err


def test_validation_with_flipped_inputs_tracks_input_use(tmp_path: Path) -> None:
    """``val_input_flip`` logs a second validation with the horizon's inputs negated: on driven
    oscillators a network that reads its inputs scores differently under the flip, and the curve
    file carries both columns."""
    import csv as _csv

    from dynfm.networks.transformer import DynTransformer, preset
    from dynfm.training.config import TrainConfig
    from dynfm.training.step import TrainingData, validation_loss
    from dynfm.training.synthetic import damped_oscillators
    from dynfm.training.trainer import train

    data = damped_oscillators(64, 48, d_x=2, driven=True, seed=1)
    net = DynTransformer(preset("st-200k"))
    cfg = TrainConfig(steps=4, batch_size=8, val_every=2, seq_len=48, val_input_flip=True, ckpt_every=10**9)
    train(net, data, data, cfg, out_dir=tmp_path / "run")
    rows = list(_csv.DictReader((tmp_path / "run" / "loss.csv").open()))
    flipped = [r["val_loss_inputs_flipped"] for r in rows if r["val_loss_inputs_flipped"]]
    assert len(flipped) == 2 and all(float(v) > 0 for v in flipped)
    prepared = TrainingData(data, net.cfg.max_dx, net.cfg.max_du, "test")
    true = validation_loss(net, prepared, cfg, 0, 1, False)
    assert validation_loss(net, prepared, cfg, 0, 1, False, flip_future_inputs=True) != true
