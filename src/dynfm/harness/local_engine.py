"""The local engine (``--engine local``): each run's fit and predict in a child process of its own.

``fork`` where the platform has it, so the loaded data is shared, not copied; the parent enforces
``timeouts.fit_s`` and ``timeouts.predict_s`` separately and kills a child that exceeds them. A
thread cannot be killed, so a hanging model in a thread would hang the matrix; a process can. A
model that hangs or dies is recorded as ``failed`` with the reason and the matrix goes on.
``--workers N`` runs N such children at once. The parent never initializes CUDA, so children
can. The child gets the shape of the truth, never its values; the parent scores and records
(`dynfm.harness.run_cell`).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import wait as mp_wait
from typing import Any

import numpy as np

from dynfm.harness.model_spec import ModelSpec, resolve_model
from dynfm.harness.protocol import Protocol
from dynfm.harness.run_cell import PROGRESS_EVENTS, Outcome, fit_predict, record_of, short_traceback
from dynfm.harness.run_data import Cell, DataCache, RunData


@dataclass
class _Job:
    """A run in a child process: where it is, its deadline, and what it reported so far."""

    cell: Cell
    data: RunData
    proc: Any
    conn: Any
    deadline: float
    phase: str = "fit"
    t_start: float = 0.0
    outcome: Outcome = field(default_factory=Outcome)


def _mp_context() -> Any:
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def _child_entry(
    conn: Any,
    model_spec_str: str,
    model_spec: ModelSpec | None,
    budget: dict[str, Any],
    data: RunData,
    seed: int,
    batch_size: int,
    threads: int | None,
) -> None:
    """Child process: resolve the model (cheap under fork: modules are already imported), run."""
    try:
        spec = model_spec if model_spec is not None else resolve_model(model_spec_str)
    except BaseException as exc:  # noqa: BLE001
        conn.send(("error", "init", short_traceback(exc)))
        return

    def emit(*msg: Any) -> None:
        conn.send(msg)

    fit_predict(spec, budget, data, seed, batch_size, emit, threads)
    conn.close()


def run_local(
    model: ModelSpec,
    protocol: Protocol,
    cells: list[Cell],
    *,
    name: str,
    zero_shot: bool,
    workers: int,
    on_record: Callable[[dict[str, Any]], None],
    on_start: Callable[[Cell], None],
    cache: DataCache,
    budget: dict[str, Any],
    threads: int | None = None,
) -> None:
    """N child processes at a time; each run's fit and predict are killed at their deadlines.

    ``threads``: torch threads per child (default: the CPU count divided by ``workers``).
    """
    ctx = _mp_context()
    pass_spec = model if ctx.get_start_method() == "fork" else None
    threads = threads or max(1, (os.cpu_count() or 1) // max(1, workers))
    queue = list(cells)
    running: list[_Job] = []
    try:
        while queue or running:
            while queue and len(running) < workers:
                cell = queue.pop(0)
                on_start(cell)
                data = cache.run_data(protocol, cell, zero_shot=zero_shot)
                # the child gets the shape of the truth, never its values (a zero-stride NaN view)
                blind = dataclasses.replace(
                    data, x_future=np.broadcast_to(np.float32(np.nan), data.x_future.shape), simulation_truth=None
                )
                parent_conn, child_conn = ctx.Pipe(duplex=False)
                proc = ctx.Process(
                    target=_child_entry,
                    args=(child_conn, model.spec, pass_spec, budget, blind, cell.seed, protocol.batch_size, threads),
                    daemon=False,  # a model may start its own worker processes
                )
                proc.start()
                child_conn.close()
                now = time.monotonic()
                running.append(_Job(cell, data, proc, parent_conn, deadline=now + protocol.fit_timeout_s, t_start=now))
            timeout = max(0.0, min(j.deadline for j in running) - time.monotonic())
            ready = mp_wait([j.conn for j in running], timeout=min(timeout, 1.0))
            now = time.monotonic()
            for job in list(running):
                why: str | None = None
                finished = False
                if job.conn in ready:
                    try:
                        msg = job.conn.recv()
                    except (EOFError, OSError):
                        job.proc.join(5)
                        code = job.proc.exitcode
                        why = (
                            f"{job.phase}: the model process died (exit code {code}"
                            f"{', killed by signal ' + str(-code) if code is not None and code < 0 else ''})"
                        )
                        finished = True
                    else:
                        job.outcome.add(*msg)
                        if msg[0] == "fit_done":
                            job.phase = "predict"
                            job.deadline = now + protocol.predict_timeout_s
                        elif msg[0] not in PROGRESS_EVENTS:
                            finished = True
                elif now >= job.deadline:
                    limit = protocol.fit_timeout_s if job.phase == "fit" else protocol.predict_timeout_s
                    why = (
                        f"{job.phase}: timed out after {limit:g} s (timeouts.{job.phase}_s of protocol {protocol.name})"
                    )
                    finished = True
                if finished:
                    _stop(job)
                    running.remove(job)
                    rec = record_of(job.outcome, name=name, protocol=protocol, cell=job.cell, data=job.data, why=why)
                    on_record(rec)
    finally:
        for job in running:
            _stop(job)


def _stop(job: _Job) -> None:
    try:
        job.conn.close()
    except OSError:
        pass
    if job.proc.is_alive():
        job.proc.join(0.5)
    if job.proc.is_alive():
        job.proc.kill()
        job.proc.join(5)
