"""``dynfm bench plan``: what a protocol costs before anyone runs it.

For each built-in model the plan counts the runs of the protocol's matrix and, for the models
that train by gradient steps, the optimizer steps of every fit — from the published manifests'
training-subset sizes and the model's own defaults merged with the protocol's budget, the same
rule the model's fit applies, which the model's class states (`planned_fit_steps`; the trainer's
``steps = min(steps, ceil(epochs · N / batch))`` for the transformers); early stopping can only
end a fit sooner, so these are upper bounds. It then times a few real training steps of
each network on the chosen device (`training_step` of the class) and multiplies. Nothing is extrapolated from another
protocol's results: the estimate is steps × measured seconds per step, stated as such.

Time-capped budgets (``max_seconds``) bound a fit by the clock instead; the plan uses the
smaller of the two.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

from dynfm.data import registry
from dynfm.data.manifest import Manifest
from dynfm.harness.protocol import DatasetEntry, Protocol
from dynfm.harness.submission import RUNS_AT_ZERO
from dynfm.models import catalog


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
    return Manifest.load(registry.resolve(spec).published_manifest)


@functools.cache
def _pool(spec: str, split: str, fraction: float, repeat: int) -> int:
    m = _published(spec)
    return len(m.split_ids(split) if split != "train" else m.fraction_ids(fraction, repeat))


def pool_size(d: DatasetEntry, fraction: float, repeat: int) -> int:
    """Training trajectories of one cell, from the published manifest of the dataset it trains on."""
    src = d.train_source  # a transfer entry trains on another dataset
    return _pool(src.id, src.train_split, float(fraction), int(repeat))


def trajectory_length(d: DatasetEntry) -> int | None:
    """Steps per trajectory of the dataset a cell trains on (the manifest's ``schema.L``)."""
    length = (_published(d.train_source.id).data.get("schema") or {}).get("L")
    return int(length) if length else None


def fit_steps(model: str, n_train: int, budget: dict[str, Any], *, traj_len: int | None = None) -> int:
    """Optimizer steps of one fit (upper bound), as the model's class plans them; 0 if it runs none."""
    return catalog.entry(model).planned_fit_steps(n_train, budget, traj_len=traj_len) or 0


def seconds_per_step(model: str, device: str, budget: dict[str, Any] | None = None, steps: int = 4) -> float:
    """Median wall time of one real training step of the model's own network at ``budget``'s batch size
    (its class builds the step), on one torch thread: the harness gives each of a 2-core box's two
    workers one thread."""
    import torch  # only when timing is asked for

    from dynfm.training.step import seconds_per_step as time_step

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        step = catalog.builtin_class(model).training_step(device, budget)
        if step is None:
            raise ValueError(f"{model}: trains by no optimizer steps; nothing to time")
        return time_step(step, device, steps)
    finally:
        torch.set_num_threads(before)


def plan(protocol: Protocol, models: list[str], *, device: str = "cpu", time_steps: bool = True) -> list[ModelPlan]:
    """One `ModelPlan` per model of the protocol's matrix."""
    out = []
    for model in models:
        entry = catalog.entry(model)
        cells = protocol.cells(entry.kind in RUNS_AT_ZERO)
        budget = protocol.budget(*catalog.budget_keys(model))
        trains = entry.trains_by_steps
        steps, fits, capped = 0, 0, 0.0
        sps = seconds_per_step(model, device, budget) if (trains and time_steps) else None
        for d, f, r in cells:
            if f == 0:
                continue
            fits += 1
            if not trains:
                continue
            n = fit_steps(model, pool_size(d, f, r), budget, traj_len=trajectory_length(d))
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
    if any(p.steps for p in plans) and all(p.seconds_per_step is None for p in plans):
        # nothing was timed (--no-timing): a total of 0.0 h would read as a measurement
        lines.append(
            f"training total: not timed ({sum(p.steps for p in plans):,} optimizer steps in all; "
            "run without --no-timing to time real steps on this device)"
        )
        return "\n".join(lines)
    lines.append(
        f"training total ≈ {total:.1f} h on {device} (steps × measured s/step; validation passes and the "
        "prediction of test windows come on top, early stopping only shortens it)"
    )
    return "\n".join(lines)
