"""One training step: the batch of a step, its loss, the validation loss, and the time a step takes.

Every step draws its batch, context lengths, masks, augmentation and noise from
``np.random.default_rng([seed, step])`` — a pure function of the step, which is what makes the
trainer's resume exact (`dynfm.training.trainer`). Per sample a context length ``c`` is drawn;
states from ``c`` on become placeholders, ``mask_rate`` of the context states are masked, the
window is normalized with its context statistics, and the loss is the error of every position's
next ``patch`` states (in context-normalized units, valid dims only; Huber beyond
``huber_delta``, MSE within). The validation loss is the horizon MSE at a fixed context, the
quantity the benchmark scores.

`make_training_step` and `seconds_per_step` are the public way to time a real step of a network
(``dynfm bench plan`` multiplies it by the planned steps) without running the trainer.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable

import numpy as np
import torch
import torch.distributed as dist

from dynfm.data.trajectory import TrajectorySet
from dynfm.networks.transformer import DynTransformer, build_features, horizon_from_output
from dynfm.training.config import TrainConfig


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


class TrainingData:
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


def sample_batch(
    data: TrainingData, step: int, cfg: TrainConfig, rank: int = 0, world: int = 1
) -> dict[str, torch.Tensor]:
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
    data: TrainingData,
    cfg: TrainConfig,
    rank: int,
    world: int,
    autocast: bool,
    val_scale: np.ndarray | None = None,
    flip_future_inputs: bool = False,
) -> float:
    """Horizon error at the fixed context ``val_context``, over all ranks.

    ``flip_future_inputs``: the horizon's inputs negated (the context's stay true), so that the
    ratio of the two errors says how much the network's forecast depends on the inputs it is given.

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
        if flip_future_inputs:
            u = torch.cat([u[:, :c], -u[:, c:]], dim=1)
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


def make_training_step(
    model: torch.nn.Module, data: TrajectorySet, cfg: TrainConfig, device: torch.device | str
) -> Callable[[], None]:
    """A closure that runs one real optimizer step (batch, loss, backward, AdamW) of ``model`` on ``data``.

    The same batch sampling, loss and precision as the trainer, on ``device``; each call draws the
    batch of step 0 again, so repeated calls cost the same.
    """
    dev = torch.device(device)
    model = model.to(dev)
    base = model.module if hasattr(model, "module") else model
    prepared = TrainingData(data, base.cfg.max_dx, base.cfg.max_du, "training step")
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr)
    bf16 = use_bf16(cfg.precision, dev)

    def step() -> None:
        batch = {k: v.to(dev) for k, v in sample_batch(prepared, 0, cfg).items()}
        loss = training_loss(model, batch, cfg, bf16)
        opt.zero_grad()
        loss.backward()
        opt.step()

    return step


def seconds_per_step(step: Callable[[], None], device: torch.device | str, steps: int = 4) -> float:
    """Median wall time of ``steps`` calls of ``step`` after one warm-up call (allocations, kernels)."""
    dev = torch.device(device)
    step()
    times = []
    for _ in range(steps):
        if dev.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        step()
        if dev.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]
