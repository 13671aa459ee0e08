"""One training loop for pretraining, fine-tuning and training from scratch.

The three differ only in their :class:`TrainConfig` (PAPER.md, "Model Training"):

* pretraining: scale-and-shift augmentation ``x' = a·x + b`` (``augment_scale``, ``augment_shift``);
* fine-tuning: a checkpoint as the start, a lower learning rate, fewer epochs, Gaussian state
  noise (``state_noise``) and early stopping on the validation loss (``patience``);
* from scratch (``st``): like fine-tuning, from random weights.

Every step draws its batch, context lengths, masks, augmentation and noise from
``np.random.default_rng([seed, step])`` — a pure function of the step. That is what makes resume
exact: the checkpoint holds the weights, the AdamW moments and a few counters, and the run after
a kill continues bit-for-bit as if it had never stopped. Under DDP every rank draws the same
global batch and trains on its slice ``rank::world``, so N processes see the same data as one.

Per sample a context length ``c`` is drawn; states from ``c`` on become placeholders, 10 % of the
context states are masked, the window is normalized with its context statistics, and the loss is
the error of every position's next ``patch`` states (in context-normalized units, valid dims
only; Huber beyond ``huber_delta``, MSE within).
The validation loss is the horizon MSE at a fixed context, the quantity the benchmark scores.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import signal
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.transformer import DynTransformer, build_features, horizon_from_output
from dynfm.training import checkpoint as ckpt

# Fields that may differ between a run and its resumption (they do not change the trajectory of
# the optimization up to the point of the checkpoint).
# Fault injection for tests: SIGKILL this process right after the given step (and its checkpoint).
_FAULT_KILL_AT = int(os.environ["DYNFM_FAULT_KILL_AT_STEP"]) if os.environ.get("DYNFM_FAULT_KILL_AT_STEP") else None

RESUMABLE_CHANGES = {"steps", "epochs", "max_seconds", "log_every", "ckpt_every", "keep_checkpoints"}
LOSS_UNITS = ("context", "data")
LOSS_POSITIONS = ("all", "horizon")
VAL_METRICS = ("context", "mse")


@dataclass
class TrainConfig:
    """Everything that decides a training run; stored in each checkpoint and checked on resume."""

    steps: int = 1000  # optimizer steps (upper bound if `epochs` is also set)
    epochs: float | None = None  # if set: steps = min(steps, ceil(epochs * N / batch_size))
    batch_size: int = 64  # global batch, split over DDP ranks
    lr: float = 1e-3
    min_lr_ratio: float = 0.1  # cosine decay ends at lr * min_lr_ratio
    warmup_steps: int = 100
    weight_decay: float = 0.05
    beta1: float = 0.9
    beta2: float = 0.95
    grad_clip: float = 1.0
    # Huber threshold in context-normalized units (None: plain MSE). A context that happens to be
    # nearly flat makes its horizon huge in its own units; without this, those few windows dominate.
    huber_delta: float | None = 1.0
    mask_rate: float = 0.1  # fraction of context states hidden from the input
    seq_len: int = 64  # training window length (a random sub-window of longer trajectories)
    ctx_min: int = 16  # short contexts give noisy per-window stats that dominate the loss
    ctx_max: int = 48
    augment_scale: tuple[float, float] | None = None  # pretraining: a ~ U[lo, hi] per row and dim
    augment_shift: tuple[float, float] | None = None  # pretraining: b ~ U[lo, hi] per row and dim
    state_noise: float = 0.0  # fine-tuning: std of Gaussian input-state noise, normalized units
    val_every: int = 100
    val_context: int | None = None  # default seq_len // 2
    val_max_rows: int = 512
    patience: int | None = None  # early stopping: evaluations without improvement before stopping
    restore_best: bool = True  # end with the best-validation weights
    ckpt_every: int = 100
    keep_checkpoints: int = 2
    log_every: int = 10
    precision: str = "auto"  # "auto" (bf16 autocast where supported), "bf16" or "fp32"
    seed: int = 0
    max_seconds: float | None = None  # wall-clock guard; stops cleanly and checkpoints, and says so
    # The second recipe (docs/recipe.md). Defaults are the first recipe's behaviour.
    warmup_frac: float | None = None  # if set: warm-up = this fraction of the planned steps
    # "context": errors in context-normalized units (first recipe); "data": in the units of the data
    # the trainer is given (the fine-tuning predictors standardize by the training pool, so this is
    # the benchmark's nmse), so a nearly flat context no longer makes its horizon huge.
    loss_units: str = "context"
    # "all": every position's next states (first recipe); "horizon": only targets at t >= the
    # window's context length, the states the benchmark scores.
    loss_positions: str = "all"
    augment_flip: bool = False  # pretraining: random sign per state dimension and per action
    augment_permute: bool = False  # pretraining: random order of each row's state dimensions
    # "context": horizon MSE in context-normalized units (first recipe); "mse": the benchmark's MSE
    # (squared error summed over dimensions, in data units times `val_scale` given to train()).
    val_metric: str = "context"

    def __post_init__(self) -> None:
        if self.precision not in ("auto", "bf16", "fp32"):
            raise ValueError(f"TrainConfig.precision must be auto, bf16 or fp32, got {self.precision!r}")
        for name, allowed in (
            ("loss_units", LOSS_UNITS),
            ("loss_positions", LOSS_POSITIONS),
            ("val_metric", VAL_METRICS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"TrainConfig.{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}")
        if self.warmup_frac is not None and not 0.0 <= float(self.warmup_frac) < 1.0:
            raise ValueError(f"TrainConfig.warmup_frac must be in [0, 1), got {self.warmup_frac}")
        if self.max_seconds is not None and not float(self.max_seconds) > 0:
            raise ValueError(
                "TrainConfig.max_seconds must be > 0 (a budget in which no optimizer step fits), "
                f"got {self.max_seconds}"
            )
        if self.epochs is not None and not float(self.epochs) > 0:
            raise ValueError(f"TrainConfig.epochs must be > 0 (a budget of no optimizer step), got {self.epochs}")
        for name in ("steps", "batch_size", "seq_len", "ctx_min", "ctx_max", "val_every", "ckpt_every"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.mask_rate < 1.0:
            raise ValueError(f"TrainConfig.mask_rate must be in [0, 1), got {self.mask_rate}")
        for name in ("augment_scale", "augment_shift"):
            v = getattr(self, name)
            if v is not None:
                setattr(self, name, (float(v[0]), float(v[1])))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        for k in ("augment_scale", "augment_shift"):
            if d[k] is not None:
                d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"TrainConfig: unknown keys {unknown}; known: {sorted(names)}")
        return cls(**d)


@dataclass
class TrainResult:
    steps: int
    tokens: int
    wall_seconds: float
    train_loss: float | None
    best_val: float | None
    best_step: int | None
    stopped_early: bool
    history: list[dict[str, Any]] = field(default_factory=list)
    out_dir: str | None = None
    cpu_seconds: float = 0.0  # process CPU time over all threads (core-seconds), summed over resumes
    steps_planned: int = 0  # the schedule's length; steps < steps_planned only if stopped_by says why
    warmup_steps: int = 0
    peak_lr: float = 0.0
    stopped_by: str = "schedule"  # "schedule" (all planned steps), "patience" or "max_seconds"


# ----------------------------------------------------------------------------- helpers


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


def use_bf16(precision: str, device: torch.device) -> bool:
    """bf16 autocast only where the hardware has native bf16 (AVX-512 BF16 / AMX, or a GPU)."""
    if precision == "fp32":
        return False
    if precision == "bf16":
        return True
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    checker = getattr(torch.cpu, "_is_avx512_bf16_supported", None)
    return bool(checker and checker())


def attention_backend(device_type: str, bf16: bool) -> contextlib.AbstractContextManager:
    """SDPA's math kernel for bf16 on CPU, its default kernel otherwise.

    Measured on this project's Sapphire Rapids CPU (batch 64 x 64 steps, 4 heads of 32): the CPU
    flash kernel's bf16 backward is ~4x slower than the math kernel, and it alone made bf16
    training slower than fp32; with the math kernel bf16 autocast is the fastest setting.
    """
    if device_type == "cpu" and bf16:
        from torch.nn.attention import SDPBackend, sdpa_kernel

        return sdpa_kernel(SDPBackend.MATH)
    return contextlib.nullcontext()


def warmup_of(cfg: TrainConfig, total: int) -> int:
    """Warm-up steps: ``warmup_frac`` of the planned steps if set, else ``warmup_steps``."""
    if cfg.warmup_frac is not None:
        return max(1, math.ceil(cfg.warmup_frac * total)) if cfg.warmup_frac > 0 else 0
    return cfg.warmup_steps


def lr_at(step: int, cfg: TrainConfig, total: int) -> float:
    """Linear warm-up to ``lr``, then cosine decay to ``lr * min_lr_ratio`` at ``total`` steps."""
    warm = warmup_of(cfg, total)
    if step < warm:
        return cfg.lr * (step + 1) / warm
    span = max(1, total - warm)
    progress = min(1.0, (step - warm) / span)
    lo = cfg.lr * cfg.min_lr_ratio
    return lo + 0.5 * (cfg.lr - lo) * (1.0 + math.cos(math.pi * progress))


def total_steps(cfg: TrainConfig, n_rows: int) -> int:
    if cfg.epochs is None:
        return cfg.steps
    return max(1, min(cfg.steps, math.ceil(cfg.epochs * n_rows / cfg.batch_size)))


class _Data:
    """The arrays of a TrajectorySet that training reads, checked against the model's maxima."""

    def __init__(self, ts: TrajectorySet, max_dx: int, max_du: int, what: str) -> None:
        if ts.d_x > max_dx or ts.d_u > max_du:
            raise ValueError(f"{what}: d_x={ts.d_x}, d_u={ts.d_u} exceed the model maxima d_x<={max_dx}, d_u<={max_du}")
        if len(ts) == 0:
            raise ValueError(f"{what}: the trajectory set is empty")
        self.x = ts.x
        self.u = ts.u
        dims = ts.extra.get("d_x")
        self.dims = np.full(len(ts), ts.d_x, np.int64) if dims is None else np.asarray(dims, np.int64)
        if self.dims.shape != (len(ts),) or self.dims.min() < 1 or self.dims.max() > ts.d_x:
            raise ValueError(f"{what}: extra['d_x'] must hold one dimension in 1..{ts.d_x} per row")

    @property
    def n(self) -> int:
        return int(self.x.shape[0])

    @property
    def length(self) -> int:
        return int(self.x.shape[1])


def sample_batch(data: _Data, step: int, cfg: TrainConfig, rank: int = 0, world: int = 1) -> dict[str, torch.Tensor]:
    """The global batch of ``step`` (a pure function of seed and step), this rank's slice of it."""
    rng = np.random.default_rng([cfg.seed, step])
    b = cfg.batch_size
    t = min(cfg.seq_len, data.length)
    idx = rng.integers(0, data.n, size=b)
    start = rng.integers(0, data.length - t + 1, size=b)
    lo = max(1, min(cfg.ctx_min, t - 1))
    hi = max(lo, min(cfg.ctx_max, t - 1))
    ctx = rng.integers(lo, hi + 1, size=b)
    mask = rng.random((b, t)) < cfg.mask_rate
    steps = start[:, None] + np.arange(t)[None, :]
    x = data.x[idx[:, None], steps].astype(np.float32)
    u = data.u[idx[:, None], steps].astype(np.float32)
    dx = x.shape[-1]
    if cfg.augment_scale is not None:
        x = x * rng.uniform(*cfg.augment_scale, size=(b, 1, dx)).astype(np.float32)
    if cfg.augment_shift is not None:
        x = x + rng.uniform(*cfg.augment_shift, size=(b, 1, dx)).astype(np.float32)
    dims = data.dims[idx]
    if cfg.augment_permute:  # a random order of each row's true dimensions; padding stays last
        keys = rng.random((b, dx)) + (np.arange(dx)[None, :] >= dims[:, None])
        x = np.take_along_axis(x, np.argsort(keys, axis=1)[:, None, :], axis=2)
    if cfg.augment_flip:  # x -> -x per dimension (and u -> -u per channel) is again a dynamical system
        x = x * rng.choice(np.array([-1.0, 1.0], np.float32), size=(b, 1, dx))
        u = u * rng.choice(np.array([-1.0, 1.0], np.float32), size=(b, 1, u.shape[-1]))
    x = x * (np.arange(dx)[None, None, :] < dims[:, None, None])  # keep padded dims exactly zero
    noise = None
    if cfg.state_noise > 0:
        noise = (rng.standard_normal((b, t, dx)) * cfg.state_noise).astype(np.float32)
    sl = slice(rank, None, world)
    out = {
        "x": torch.from_numpy(np.ascontiguousarray(x[sl])),
        "u": torch.from_numpy(np.ascontiguousarray(u[sl])),
        "ctx": torch.from_numpy(ctx[sl]),
        "mask": torch.from_numpy(mask[sl]),
        "d_x": torch.from_numpy(dims[sl]),
    }
    if noise is not None:
        out["noise"] = torch.from_numpy(np.ascontiguousarray(noise[sl]))
    return out


def patch_loss(
    out: torch.Tensor,
    target: torch.Tensor,
    dim_valid: torch.Tensor,
    huber_delta: float | None = None,
    *,
    scale: torch.Tensor | None = None,
    first_target: torch.Tensor | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Sum of squared (or Huber) errors of every position's next ``patch`` states, and the count.

    ``out [B, T, P, D]``: position ``t``, patch ``p`` predicts ``target[t + 1 + p]``. The Huber
    form is ``e²`` for ``|e| <= delta`` and ``2·delta·|e| - delta²`` beyond (MSE-scaled).
    ``scale [B, D]`` multiplies each error first (the context std: errors in data units);
    ``first_target [B]`` counts only targets at steps ``>= first_target`` (the horizon).
    """
    t = out.shape[1]
    sse = out.new_zeros(())
    count = out.new_zeros(())
    for p in range(out.shape[2]):
        if t - 1 - p <= 0:
            continue
        diff = out[:, : t - 1 - p, p] - target[:, 1 + p :]
        if scale is not None:
            diff = diff * scale[:, None, :]
        w = dim_valid[:, None, :].expand_as(diff)
        if first_target is not None:
            steps = torch.arange(1 + p, t, device=out.device)
            w = w * (steps[None, :] >= first_target[:, None]).to(w.dtype)[..., None]
        if huber_delta is None:
            err = diff**2 * w
        else:
            a = diff.abs()
            err = torch.where(a <= huber_delta, diff**2, 2 * huber_delta * a - huber_delta**2) * w
        sse = sse + err.sum()
        count = count + w.sum()
    return sse, count


def training_loss(
    model: torch.nn.Module, batch: dict[str, torch.Tensor], cfg: TrainConfig, autocast: bool
) -> torch.Tensor:
    """Loss of one (rank-local) batch: masked, normalized, patch-2 next-state MSE."""
    base = model.module if hasattr(model, "module") else model
    win = build_features(
        batch["x"],
        batch["u"],
        batch["ctx"],
        base.cfg,
        d_x=batch["d_x"],
        state_mask=batch["mask"],
        input_noise=batch.get("noise"),
    )
    dev = win.feats.device.type
    with torch.autocast(dev, dtype=torch.bfloat16, enabled=autocast), attention_backend(dev, autocast):
        out = model(win.feats)
    sse, count = patch_loss(
        out.float(),
        win.x_norm,
        win.dim_valid,
        cfg.huber_delta,
        scale=win.std if cfg.loss_units == "data" else None,
        first_target=batch["ctx"] if cfg.loss_positions == "horizon" else None,
    )
    return sse / count.clamp_min(1.0)


@torch.no_grad()
def validation_loss(
    model: DynTransformer,
    data: _Data,
    cfg: TrainConfig,
    rank: int,
    world: int,
    autocast: bool,
    val_scale: np.ndarray | None = None,
) -> float:
    """Horizon error at the fixed context ``val_context``, over all ranks.

    ``val_metric="context"``: MSE per dimension in context-normalized units (the first recipe).
    ``val_metric="mse"``: the benchmark's MSE — squared error summed over the state dimensions and
    averaged over steps and windows, in data units times ``val_scale [D]`` (the fine-tuning
    predictors pass the pool std, so the figure is in the dataset's own units).
    """
    t = min(cfg.seq_len, data.length)
    c = cfg.val_context or t // 2
    c = max(1, min(c, t - 1))
    rows = np.arange(min(data.n, cfg.val_max_rows))[rank::world]
    sse = torch.zeros(())
    count = torch.zeros(())
    was_training = model.training
    model.eval()
    for chunk in np.array_split(rows, max(1, math.ceil(len(rows) / 256))):
        if len(chunk) == 0:
            continue
        x = torch.from_numpy(data.x[chunk, :t])
        u = torch.from_numpy(data.u[chunk, :t])
        win = build_features(x, u, c, model.cfg, d_x=torch.from_numpy(data.dims[chunk]))
        dev = win.feats.device.type
        with torch.autocast(dev, dtype=torch.bfloat16, enabled=autocast), attention_backend(dev, autocast):
            out = model(win.feats)
        pred = horizon_from_output(out.float(), c, t - c)
        w = win.dim_valid[:, None, :]
        diff = pred - win.x_norm[:, c:t]
        if cfg.val_metric == "mse":
            diff = diff * win.std[:, None, :]
            if val_scale is not None:
                sc = torch.ones(diff.shape[-1])
                sc[: len(val_scale)] = torch.as_tensor(val_scale, dtype=torch.float32)
                diff = diff * sc
            sse += ((diff**2) * w).sum()
            count += float(len(chunk) * (t - c))
        else:
            sse += ((diff**2) * w).sum()
            count += w.sum() * (t - c)
    model.train(was_training)
    if world > 1:
        buf = torch.stack([sse, count])
        dist.all_reduce(buf)
        sse, count = buf[0], buf[1]
    return float(sse / count.clamp_min(1.0))


def write_curves(out_dir: Path, history: list[dict[str, Any]]) -> None:
    """``loss.csv`` (one row per log/validation event) and ``loss.png``, both written atomically."""
    cols = ["step", "lr", "train_loss", "val_loss", "tokens", "elapsed_s", "tokens_per_s"]
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore")
    wr.writeheader()
    for row in history:
        wr.writerow({k: row.get(k, "") for k in cols})
    ckpt.atomic_write_text(out_dir / "loss.csv", buf.getvalue())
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
    ckpt.atomic_write_bytes(out_dir / "loss.png", png.getvalue())


# ----------------------------------------------------------------------------- the loop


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
    data = _Data(train_set, mcfg.max_dx, mcfg.max_du, "training set")
    vdata = _Data(val_set, mcfg.max_dx, mcfg.max_du, "validation set") if val_set is not None and len(val_set) else None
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
    }
    best_state: dict[str, torch.Tensor] | None = None
    out = Path(out_dir) if out_dir is not None else None
    ck_root = out / "checkpoints" if out is not None else None
    if out is not None and resume:
        last = ckpt.latest_checkpoint(ck_root)
        if last is not None:
            meta = ckpt.read_config(last)
            saved = dict(meta.get("train_state", {}).get("train_config", {}))
            now = cfg.to_dict()
            diffs = [
                k for k in sorted(set(saved) | set(now)) if k not in RESUMABLE_CHANGES and saved.get(k) != now.get(k)
            ]
            if diffs:
                raise ckpt.CheckpointError(
                    f"{last}: cannot resume, the training config differs in "
                    + ", ".join(f"{k} (checkpoint {saved.get(k)!r}, now {now.get(k)!r})" for k in diffs)
                    + "; use a new --out folder or the same settings"
                )
            meta = ckpt.load_checkpoint(last, model, opt, expected_config=mcfg.to_dict())
            state.update(meta["train_state"]["state"])
            if (out / "best" / ckpt.CONFIG_FILE).is_file():
                best_model = DynTransformer(mcfg)
                ckpt.load_model_state(out / "best", best_model, expected_config=mcfg.to_dict())
                best_state = {k: v.clone() for k, v in best_model.state_dict().items()}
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
            )
            write_curves(out, state["history"])
        if world > 1:
            dist.barrier()

    while state["step"] < n_total:
        step = int(state["step"])
        lr = lr_at(step, cfg, n_total)
        for g in opt.param_groups:
            g["lr"] = lr
        batch = {k: v.to(device) for k, v in sample_batch(data, step, cfg, rank, world).items()}
        loss = training_loss(net, batch, cfg, bf16)
        if not torch.isfinite(loss):
            raise RuntimeError(f"training diverged at step {step}: loss is {float(loss)}; lower the learning rate")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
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
            val = validation_loss(model, vdata, cfg, rank, world, bf16, val_scale)
            state["history"].append({"step": state["step"], "val_loss": val, "elapsed_s": round(elapsed, 3)})
            if state["best_val"] is None or val < state["best_val"]:
                state["best_val"], state["best_step"], state["bad_evals"] = val, state["step"], 0
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
                if out is not None and rank == 0:
                    ckpt.save_model(out / "best", best_state, mcfg.to_dict(), info={"step": state["step"], "val": val})
            else:
                state["bad_evals"] += 1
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
            "weights": "best validation" if (cfg.restore_best and best_state is not None) else "last step",
            "train_config": cfg.to_dict(),
            "world_size": world,
            "bf16_autocast": bf16,
        }
        ckpt.save_model(out, model.state_dict(), mcfg.to_dict(), info=meta)
        ckpt.atomic_write_text(out / "train_result.json", json.dumps(asdict(result), indent=2) + "\n")
        write_curves(out, state["history"])
    return result
