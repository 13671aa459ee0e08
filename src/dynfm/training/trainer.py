"""One training loop for pretraining, fine-tuning and training from scratch.

The three differ only in their :class:`TrainConfig` (docs/paper.md, "What the paper specifies"):

* pretraining: scale-and-shift augmentation ``x' = a·x + b`` (``augment_scale``, ``augment_shift``);
* fine-tuning: a checkpoint as the start, a lower learning rate, fewer epochs, Gaussian state
  noise (``state_noise``) and early stopping on the validation loss (``patience``);
* from scratch (``st``): like fine-tuning, from random weights.

Every step draws its batch, context lengths, masks, augmentation and noise from
``np.random.default_rng([seed, step])`` — a pure function of the step. That is what makes resume
exact: the checkpoint holds the weights, the AdamW moments and a few counters, and the run after
a kill continues bit-for-bit as if it had never stopped. Under DDP every rank draws the same
global batch and trains on its slice ``rank::world``, so N processes see the same data as one.
The batch, the loss and the validation loss of a step are `dynfm.training.step`; the
configuration and the schedule `dynfm.training.config`; checkpoints `dynfm.training.checkpoint`.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import os
import signal
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist

from dynfm.data.trajectory import TrajectorySet
from dynfm.fileio import atomic_write_bytes, atomic_write_text
from dynfm.networks import model_folder
from dynfm.networks.transformer import DynTransformer, TransformerConfig
from dynfm.training import checkpoint as ckpt
from dynfm.training.config import TrainConfig, TrainResult, lr_at, total_steps, warmup_of
from dynfm.training.cost import counted_flops, cpu_seconds
from dynfm.training.step import TrainingData, sample_batch, training_loss, use_bf16, validation_loss

# Fault injection for tests: SIGKILL this process right after the given step (and its checkpoint).
_FAULT_KILL_AT = int(os.environ["DYNFM_FAULT_KILL_AT_STEP"]) if os.environ.get("DYNFM_FAULT_KILL_AT_STEP") else None

# Fields that may differ between a run and its resumption (they do not change the trajectory of
# the optimization up to the point of the checkpoint).
RESUMABLE_CHANGES = {"steps", "epochs", "max_seconds", "log_every", "ckpt_every", "keep_checkpoints"}

# ----------------------------------------------------------------------------- distributed


def dist_info() -> tuple[int, int]:
    """(rank, world size); (0, 1) outside ``torch.distributed``."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def init_distributed_from_env() -> bool:
    """Join the process group ``torchrun`` describes (gloo on CPU, nccl on GPU); False if single."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1 or dist.is_initialized():
        return dist.is_initialized()
    backend = "nccl" if torch.cuda.is_available() else "gloo"
    dist.init_process_group(backend=backend)
    return True


def write_curves(out_dir: Path, history: list[dict[str, Any]]) -> None:
    """``loss.csv`` (one row per log/validation event) and ``loss.png``, both written atomically."""
    cols = ["step", "lr", "train_loss", "val_loss", "tokens", "elapsed_s", "tokens_per_s", "val_loss_inputs_flipped"]
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    wr.writeheader()
    for row in history:
        wr.writerow({k: row.get(k, "") for k in cols})
    atomic_write_text(out_dir / "loss.csv", buf.getvalue())
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return
    fig, ax = plt.subplots(figsize=(6, 3.5))
    tr = [(r["step"], r["train_loss"]) for r in history if r.get("train_loss") not in (None, "")]
    va = [(r["step"], r["val_loss"]) for r in history if r.get("val_loss") not in (None, "")]
    if tr:
        ax.plot(*zip(*tr, strict=True), label="train (all positions, masked)")
    if va:
        ax.plot(*zip(*va, strict=True), "o-", label="validation (horizon)")
    vf = [(r["step"], r["val_loss_inputs_flipped"]) for r in history if r.get("val_loss_inputs_flipped") is not None]
    if vf:
        ax.plot(*zip(*vf, strict=True), "s--", label="validation, horizon inputs flipped")
    ax.set_xlabel("step")
    ax.set_ylabel("MSE (context-normalized)")
    if tr or va:
        ax.set_yscale("log")
        ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(out_dir / "loss.png", png.getvalue())


# ----------------------------------------------------------------------------- the loop


def _clone(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def _folder_state(folder: Path, mcfg: TransformerConfig) -> dict[str, torch.Tensor]:
    """The weights of a model folder written by this run (``best/``, a checkpoint's ``ema/``)."""
    scratch = DynTransformer(mcfg)
    model_folder.load_model_state(folder, scratch, expected_config=mcfg.to_dict())
    return _clone(scratch)


@torch.no_grad()
def _ema_update(ema: dict[str, torch.Tensor], model: torch.nn.Module, decay: float) -> None:
    """``ema <- decay · ema + (1 - decay) · weights`` for floating tensors; others are copied."""
    for k, v in model.state_dict().items():
        if v.is_floating_point():
            ema[k].mul_(decay).add_(v.detach(), alpha=1.0 - decay)
        else:
            ema[k].copy_(v)


def train(
    model: DynTransformer,
    train_set: TrajectorySet,
    val_set: TrajectorySet | None,
    cfg: TrainConfig,
    *,
    out_dir: Path | str | None = None,
    resume: bool = True,
    info: dict[str, Any] | None = None,
    log: Callable[[str], None] | None = print,
    on_step: Callable[[int], None] | None = None,
    val_scale: np.ndarray | None = None,
) -> TrainResult:
    """Train ``model`` in place. With ``out_dir``: checkpoints, curves, final model folder.

    ``resume`` continues from ``out_dir/checkpoints/latest`` when there is one (refusing a
    checkpoint whose model or training config differs). ``on_step(step)`` is called after each
    finished step (and its checkpoint); tests use it to simulate a kill. ``val_scale`` is the
    per-dimension factor of ``val_metric="mse"``.

    Any stop — the schedule's end, early stopping or the ``max_seconds`` guard — is preceded by a
    validation, so ``restore_best`` never discards the steps after the last scheduled one; the
    result says which stop it was (``stopped_by``).
    """
    rank, world = dist_info()
    if cfg.batch_size % world:
        raise ValueError(f"batch_size={cfg.batch_size} must be divisible by the {world} DDP processes")
    device = next(model.parameters()).device
    mcfg = model.cfg
    data = TrainingData(train_set, mcfg.max_dx, mcfg.max_du, "training set")
    has_val = val_set is not None and len(val_set)
    vdata = TrainingData(val_set, mcfg.max_dx, mcfg.max_du, "validation set") if has_val else None
    n_total = total_steps(cfg, data.n)
    bf16 = use_bf16(cfg.precision, device)
    say = (log if rank == 0 else None) or (lambda s: None)

    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=(cfg.beta1, cfg.beta2), weight_decay=cfg.weight_decay)
    state: dict[str, Any] = {
        "step": 0,
        "tokens": 0,
        "elapsed_s": 0.0,
        "cpu_s": 0.0,
        "best_val": None,
        "best_step": None,
        "bad_evals": 0,
        "stopped_early": False,
        "history": [],
        "loss_sum": 0.0,
        "loss_n": 0,
        "stopped_by": "schedule",
        # the fit's cost (docs/protocols.md, "Cost fields"): validation's share of the CPU time, and
        # torch's FLOP count of the first optimizer step and of the first validation pass
        "val_cpu_s": 0.0,
        "val_passes": 0,
        "step_flops": None,
        "val_pass_flops": None,
    }
    best_state: dict[str, torch.Tensor] | None = None
    ema = _clone(model) if cfg.ema_decay is not None else None
    out = Path(out_dir) if out_dir is not None else None
    ck_root = out / "checkpoints" if out is not None else None
    if out is not None and resume:
        last = ckpt.latest_checkpoint(ck_root)
        if last is not None:
            meta = model_folder.read_config(last)
            saved = dict(meta.get("train_state", {}).get("train_config", {}))
            now = cfg.to_dict()
            diffs = [
                k for k in sorted(set(saved) | set(now)) if k not in RESUMABLE_CHANGES and saved.get(k) != now.get(k)
            ]
            if diffs:
                raise model_folder.CheckpointError(
                    f"{last}: cannot resume, the training config differs in "
                    + ", ".join(f"{k} (checkpoint {saved.get(k)!r}, now {now.get(k)!r})" for k in diffs)
                    + "; use a new --out folder or the same settings"
                )
            meta = ckpt.load_checkpoint(last, model, opt, expected_config=mcfg.to_dict())
            state.update(meta["train_state"]["state"])
            if ema is not None:  # ema_decay is part of the compared config, so the folder is there
                ema = _folder_state(last / ckpt.EMA_DIR, mcfg)
            if (out / "best" / model_folder.CONFIG_FILE).is_file():
                best_state = _folder_state(out / "best", mcfg)
            say(f"resumed from {last} at step {state['step']}")

    net: torch.nn.Module = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model)
    model.train()
    t_start = time.perf_counter() - float(state["elapsed_s"])
    c_start = time.process_time() - float(state.get("cpu_s", 0.0))
    tokens_per_step = cfg.batch_size * min(cfg.seq_len, data.length)

    def save(step: int) -> None:
        if ck_root is None:
            return
        if rank == 0:
            now = {"elapsed_s": time.perf_counter() - t_start, "cpu_s": time.process_time() - c_start}
            ts = {"train_config": cfg.to_dict(), "state": {**state, **now}}
            ckpt.save_checkpoint(
                ck_root,
                step,
                model_state=model.state_dict(),
                model_config=mcfg.to_dict(),
                optimizer=opt,
                train_state=ts,
                keep=cfg.keep_checkpoints,
                ema_state=ema,
            )
            write_curves(out, state["history"])
        if world > 1:
            dist.barrier()

    def optimizer_step(batch: dict[str, torch.Tensor], step: int) -> torch.Tensor:
        loss = training_loss(net, batch, cfg, bf16)
        if not torch.isfinite(loss):
            raise RuntimeError(f"training diverged at step {step}: loss is {float(loss)}; lower the learning rate")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        return loss

    def timed_validation(**kw: Any) -> float:
        """One validation pass, its CPU time booked apart from training's (and its FLOPs counted once)."""
        c0 = cpu_seconds()
        if state["val_pass_flops"] is None:
            val, state["val_pass_flops"] = counted_flops(
                lambda: validation_loss(model, vdata, cfg, rank, world, bf16, val_scale, **kw)
            )
        else:
            val = validation_loss(model, vdata, cfg, rank, world, bf16, val_scale, **kw)
        state["val_cpu_s"] += cpu_seconds() - c0
        state["val_passes"] += 1
        return float(val)

    while state["step"] < n_total:
        step = int(state["step"])
        lr = lr_at(step, cfg, n_total)
        for g in opt.param_groups:
            g["lr"] = lr
        batch = {k: v.to(device) for k, v in sample_batch(data, step, cfg, rank, world).items()}
        if state["step_flops"] is None:  # every step has the same shapes: count one, multiply
            loss, state["step_flops"] = counted_flops(functools.partial(optimizer_step, batch, step))
        else:
            loss = optimizer_step(batch, step)
        if ema is not None:  # ramped in over the first steps: t = the steps done
            t = step + 1
            _ema_update(ema, model, min(float(cfg.ema_decay), (1.0 + t) / (10.0 + t)))
        state["step"] = step + 1
        state["tokens"] += tokens_per_step
        state["loss_sum"] += float(loss.detach())
        state["loss_n"] += 1
        done = state["step"] >= n_total
        elapsed = time.perf_counter() - t_start
        if state["step"] % cfg.log_every == 0 or done:
            mean = state["loss_sum"] / max(1, state["loss_n"])
            if world > 1:
                buf = torch.tensor([mean])
                dist.all_reduce(buf)
                mean = float(buf[0]) / world
            row = {
                "step": state["step"],
                "lr": lr,
                "train_loss": mean,
                "tokens": state["tokens"],
                "elapsed_s": round(elapsed, 3),
                "cpu_s": round(time.process_time() - c_start, 3),
                "tokens_per_s": round(state["tokens"] / max(elapsed, 1e-9), 1),
            }
            state["history"].append(row)
            state["loss_sum"], state["loss_n"] = 0.0, 0
            say(f"step {state['step']}/{n_total} loss {mean:.5f} lr {lr:.2e} {row['tokens_per_s']:.0f} tok/s")
        over_time = cfg.max_seconds is not None and elapsed >= cfg.max_seconds
        if world > 1 and cfg.max_seconds is not None:  # all ranks must agree to stop together
            flag = torch.tensor([1.0 if over_time else 0.0])
            dist.all_reduce(flag, op=dist.ReduceOp.MAX)
            over_time = bool(flag[0] > 0)
        if vdata is not None and (state["step"] % cfg.val_every == 0 or done or over_time):
            live = _clone(model) if ema is not None else None
            if ema is not None:  # validate (and keep) the average, then train on from the live weights
                model.load_state_dict(ema)
            val = timed_validation()
            event = {"step": state["step"], "val_loss": val, "elapsed_s": round(elapsed, 3)}
            if cfg.val_input_flip:
                flipped = timed_validation(flip_future_inputs=True)
                event["val_loss_inputs_flipped"] = flipped
                say(
                    f"step {state['step']} val with the horizon's inputs flipped {flipped:.5f} "
                    f"(true / flipped {val / max(flipped, 1e-12):.3f})"
                )
            state["history"].append(event)
            if state["best_val"] is None or val < state["best_val"]:
                state["best_val"], state["best_step"], state["bad_evals"] = val, state["step"], 0
                best_state = _clone(model)
                if out is not None and rank == 0:
                    best_info = {"step": state["step"], "val": val}
                    model_folder.save_model(out / "best", best_state, mcfg.to_dict(), info=best_info)
            else:
                state["bad_evals"] += 1
            if live is not None:
                model.load_state_dict(live)
            say(f"step {state['step']} val {val:.5f} (best {state['best_val']:.5f} at {state['best_step']})")
            if cfg.patience is not None and state["bad_evals"] >= cfg.patience:
                state["stopped_early"] = True
                say(f"early stop at step {state['step']}: no improvement in {cfg.patience} evaluations")
        stop = done or state["stopped_early"] or over_time
        if stop and not done:
            state["stopped_by"] = "patience" if state["stopped_early"] else "max_seconds"
            if over_time and not state["stopped_early"]:
                say(f"stopped by max_seconds={cfg.max_seconds} at step {state['step']} of {n_total}")
        if state["step"] % cfg.ckpt_every == 0 or stop:
            save(state["step"])
        if on_step is not None:
            on_step(state["step"])
        if _FAULT_KILL_AT is not None and state["step"] == _FAULT_KILL_AT:
            os.kill(os.getpid(), signal.SIGKILL)  # fault injection: the kill/resume test of the CLI
        if stop:
            break

    if cfg.restore_best and best_state is not None:
        model.load_state_dict(best_state)
    elif ema is not None:
        model.load_state_dict(ema)
    wall = time.perf_counter() - t_start
    cpu = time.process_time() - c_start
    losses = [r["train_loss"] for r in state["history"] if "train_loss" in r]
    result = TrainResult(
        steps=int(state["step"]),
        tokens=int(state["tokens"]),
        wall_seconds=wall,
        train_loss=losses[-1] if losses else None,
        best_val=state["best_val"],
        best_step=state["best_step"],
        stopped_early=bool(state["stopped_early"]),
        history=list(state["history"]),
        out_dir=str(out) if out is not None else None,
        cpu_seconds=cpu,
        steps_planned=n_total,
        warmup_steps=warmup_of(cfg, n_total),
        # the schedule rises to its peak at the end of warm-up, then decays
        peak_lr=lr_at(max(0, min(int(state["step"]) - 1, warmup_of(cfg, n_total))), cfg, n_total),
        stopped_by=str(state.get("stopped_by", "schedule")),
        val_cpu_seconds=float(state.get("val_cpu_s", 0.0)),
        val_passes=int(state.get("val_passes", 0)),
        step_flops=state.get("step_flops"),
        val_pass_flops=state.get("val_pass_flops"),
        batch_size=int(cfg.batch_size),
    )
    if out is not None and rank == 0:
        meta = {
            **(info or {}),
            "steps": result.steps,
            "tokens": result.tokens,
            "wall_seconds": round(wall, 1),
            "cpu_seconds": round(cpu, 1),
            "final_train_loss": result.train_loss,
            "best_val": result.best_val,
            "best_step": result.best_step,
            "weights": ("best validation" if (cfg.restore_best and best_state is not None) else "last step")
            + (" (moving average)" if ema is not None else ""),
            "train_config": cfg.to_dict(),
            "world_size": world,
            "bf16_autocast": bf16,
        }
        model_folder.save_model(out, model.state_dict(), mcfg.to_dict(), info=meta)
        atomic_write_text(out / "train_result.json", json.dumps(asdict(result), indent=2) + "\n")
        write_curves(out, state["history"])
    return result
