"""``dynfm bench plan``: what a protocol costs before anyone runs it.

For each built-in model the plan counts the runs of the protocol's matrix and, for the models
that train by gradient steps, the optimizer steps of every fit — from the published manifests'
training-subset sizes and the model's own defaults merged with the protocol's budget, the same
rule the trainer applies (``steps = min(steps, ceil(epochs · N / batch))``; early stopping can
only end a fit sooner, so these are upper bounds). It then times a few real training steps of
each network on the chosen device and multiplies. Nothing is extrapolated from another
protocol's results: the estimate is steps × measured seconds per step, stated as such.

Time-capped budgets (``max_seconds``) bound a fit by the clock instead; the plan uses the
smaller of the two.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import Any

from dynfm.harness.protocol import DatasetEntry, Protocol

# The built-in models that train by optimizer steps, and how to make one training step of each.
TRANSFORMERS = {"st": "st-200k", "fm-ft": "fm-3.4m", "fm-ft-control": "fm-3.4m", "fm-ft-mech": "fm-3.4m-r2"}
FNN = "fnn"


@dataclass
class ModelPlan:
    model: str
    runs: int
    fits: int
    steps: int  # upper bound over all fits
    seconds_per_step: float | None
    capped_seconds: float  # the part of the bound that comes from max_seconds budgets

    @property
    def hours(self) -> float | None:
        if self.seconds_per_step is None:
            return None
        return self.capped_seconds / 3600 + self.steps * self.seconds_per_step / 3600


@functools.cache
def _published(spec: str) -> Any:
    from dynfm.data import registry
    from dynfm.data.manifest import Manifest

    return Manifest.load(registry.resolve(spec).published_manifest)


@functools.cache
def _pool(spec: str, split: str, fraction: float, repeat: int) -> int:
    m = _published(spec)
    return len(m.split_ids(split) if split != "train" else m.fraction_ids(fraction, repeat))


def pool_size(d: DatasetEntry, fraction: float, repeat: int) -> int:
    """Training trajectories of one cell, from the published manifest of the dataset it trains on."""
    src = d.train_source  # a transfer entry trains on another dataset
    return _pool(src.id, src.train_split, float(fraction), int(repeat))


def _defaults(model: str) -> dict[str, Any]:
    from dynfm.models.registry import builtin_class

    return dict(getattr(builtin_class(model), "train_defaults", {}) or {})


def fit_steps(model: str, n_train: int, budget: dict[str, Any]) -> int:
    """Optimizer steps of one fit (upper bound)."""
    if model == FNN:
        import inspect

        from dynfm.models.fnn import FNN as FNNClass

        sig = {k: v.default for k, v in inspect.signature(FNNClass.__init__).parameters.items() if k != "self"}
        kw = {**sig, **budget}
        per_epoch = kw["steps_per_epoch"] or math.ceil(n_train * 32 / kw["batch_size"])
        planned = int(kw["max_epochs"]) * int(per_epoch)
        return planned if kw.get("max_steps") is None else min(planned, int(kw["max_steps"]))
    from dynfm.training.trainer import TrainConfig, total_steps

    kw = {**_defaults(model), **{k: v for k, v in budget.items() if k != "max_seconds"}}
    fields = set(TrainConfig.__dataclass_fields__)
    return total_steps(TrainConfig(**{k: v for k, v in kw.items() if k in fields}), n_train)


def seconds_per_step(model: str, device: str, steps: int = 4) -> float:
    """Median wall time of one real training step (batch 64 × 64 steps for the transformers)."""
    import torch

    from dynfm.models.transformer import DynTransformer, preset
    from dynfm.training.synthetic import damped_oscillators
    from dynfm.training.trainer import TrainConfig, sample_batch, training_loss, use_bf16

    dev = torch.device(device)
    if model == FNN:
        from dynfm.models.fnn import FNN as FNNClass

        fnn = FNNClass()  # the built-in's own default network, on cart-pole shapes (d_x 4, d_u 1)
        d_in = fnn.window * (4 + 1)
        net = fnn.build_net(d_in, 4).to(dev)
        opt = torch.optim.Adam(net.parameters(), lr=fnn.lr)
        z, y = torch.randn(fnn.batch_size, d_in, device=dev), torch.randn(fnn.batch_size, 4, device=dev)

        def step() -> None:
            loss = torch.nn.functional.mse_loss(net(z), y)
            opt.zero_grad()
            loss.backward()
            opt.step()
    else:
        from dynfm.training.trainer import _Data

        net = DynTransformer(preset(TRANSFORMERS[model])).to(dev)
        cfg = TrainConfig(batch_size=64)
        data = _Data(damped_oscillators(128, 64, d_x=4, driven=True, seed=0), 8, 2, "plan")
        opt = torch.optim.AdamW(net.parameters(), lr=1e-4)
        bf16 = use_bf16(cfg.precision, dev)

        def step() -> None:
            batch = {k: v.to(dev) for k, v in sample_batch(data, 0, cfg).items()}
            loss = training_loss(net, batch, cfg, bf16)
            opt.zero_grad()
            loss.backward()
            opt.step()

    step()  # warm-up (allocations, kernel selection)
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


def plan(protocol: Protocol, models: list[str], *, device: str = "cpu", time_steps: bool = True) -> list[ModelPlan]:
    """One `ModelPlan` per model of the protocol's matrix."""
    from dynfm.harness.model_spec import BUILTIN_KINDS

    out = []
    for model in models:
        zero_shot = BUILTIN_KINDS.get(model) in ("zero-shot", "training-free", "reference")
        cells = protocol.cells(zero_shot)
        budget = protocol.budget(model)
        trains = model in TRANSFORMERS or model == FNN
        steps, fits, capped = 0, 0, 0.0
        sps = seconds_per_step(model, device) if (trains and time_steps) else None
        for d, f, r in cells:
            if f == 0:
                continue
            fits += 1
            if not trains:
                continue
            n = fit_steps(model, pool_size(d, f, r), budget)
            cap = budget.get("max_seconds")
            if cap is not None and sps is not None and n * sps > float(cap):
                capped += float(cap)  # the clock ends this fit first
            else:
                steps += n
        out.append(ModelPlan(model, len(cells), fits, steps, sps, capped))
    return out


def render(protocol: Protocol, plans: list[ModelPlan], device: str) -> str:
    lines = [
        f"protocol {protocol.name}: {len(protocol.datasets)} datasets, fractions "
        f"{', '.join(f'{f:g}' for f in protocol.fractions)}, {protocol.repeats} repeats; device {device}",
        f"{'model':<16}{'runs':>6}{'fits':>6}{'steps (upper bound)':>22}{'s/step':>10}{'hours':>9}",
    ]
    total = 0.0
    for p in plans:
        sps = "–" if p.seconds_per_step is None else f"{p.seconds_per_step:.4f}"
        hours = p.hours
        total += hours or 0.0
        lines.append(
            f"{p.model:<16}{p.runs:>6}{p.fits:>6}{p.steps:>22,}{sps:>10}{'–' if hours is None else f'{hours:.1f}':>9}"
        )
    lines.append(
        f"training total ≈ {total:.1f} h on {device} (steps × measured s/step; validation passes and the "
        "prediction of test windows come on top, early stopping only shortens it)"
    )
    return "\n".join(lines)
