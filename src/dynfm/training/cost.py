"""What a fit cost, counted the same way for every model that trains with torch.

Why a module of its own: the trainer (the transformers), ``fnn`` and the harness all count FLOPs
and CPU seconds, and a benchmark that compares models per unit of compute must count them one
way. FLOPs are torch's own count (`torch.utils.flop_counter.FlopCounterMode`: matrix products,
attention and convolutions, forward and backward; element-wise work and the optimizer's update
are not counted) of one representative call, multiplied by the number of such calls. CPU seconds
are the process's CPU time (`time.process_time`, all threads: core-seconds), which, unlike wall
time, does not grow when other jobs share the machine.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")

# A best validation step in the last 10 % of the planned schedule: the fit was still improving
# when its budget ended (the compute-axis protocols, docs/protocols.md).
BUDGET_BOUND_FRACTION = 0.9


def counted_flops(fn: Callable[[], T]) -> tuple[T, int]:
    """Run ``fn()`` once under torch's FLOP counter: its result and the FLOPs it ran."""
    # imported here: torch.utils.flop_counter pulls in torch._decomp on first use (~0.3 s)
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with counter:
        out = fn()
    return out, int(counter.get_total_flops())


def cpu_seconds() -> float:
    """The process's CPU time so far (all threads), the clock every cost field uses."""
    return time.process_time()


def budget_bound(best_step: int | None, steps_planned: int, stopped_by: str) -> bool | None:
    """Whether the fit ended while improving: its best validation step lies in the last 10 % of a
    schedule it ran to the end. ``None`` when there was no validation (nothing to say)."""
    if best_step is None or steps_planned <= 0:
        return None
    return stopped_by == "schedule" and best_step > BUDGET_BOUND_FRACTION * steps_planned
