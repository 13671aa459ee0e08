"""What decides a training run: `TrainConfig`, its result, and the learning-rate schedule.

Its own module because three layers read it without running a loop: the trainer, the
transformer predictors (their ``train_defaults`` are `TrainConfig` fields) and ``dynfm bench
plan`` (`total_steps` counts a fit's optimizer steps before anyone runs it).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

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
    # Also validate with the horizon's inputs negated and log the ratio true / flipped: whether the
    # network uses its inputs at all (1.0 = it ignores them), tracked over a pretraining run.
    val_input_flip: bool = False
    # "context": horizon MSE in context-normalized units (first recipe); "mse": the benchmark's MSE
    # (squared error summed over dimensions, in data units times `val_scale` given to train()).
    val_metric: str = "context"
    # Fine-tuning: validate, keep and return an exponential moving average of the weights (decay per
    # step, ramped in as min(decay, (1 + t) / (10 + t))) instead of the last step's. At a high peak
    # learning rate the last step's weights carry optimizer noise that costs most where errors are
    # smallest (the horizon's first step); the average removes much of it. None: the last step's.
    ema_decay: float | None = None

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
        if self.ema_decay is not None and not 0.0 < float(self.ema_decay) < 1.0:
            raise ValueError(f"TrainConfig.ema_decay must be in (0, 1) or None, got {self.ema_decay}")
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
    val_cpu_seconds: float = 0.0  # the part of cpu_seconds spent in validation passes
    val_passes: int = 0
    step_flops: int | None = None  # torch's FLOP count of one optimizer step (forward + backward)
    val_pass_flops: int | None = None  # ... of one validation pass
    batch_size: int = 0  # windows per optimizer step (examples seen = steps · batch_size)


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
