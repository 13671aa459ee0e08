"""The Ray engine (``--engine ray``): each run of the matrix as one Ray task.

``ray.init(address=...)`` joins a cluster, a local instance is started otherwise. A task loads
its data on its worker (cached per worker process) and runs the model inline — a Ray worker is
already a process of its own, so there is no child process as with the local engine. The driver
keeps at most one task per CPU in flight, so that a task's deadline counts from its start, and
enforces ``fit_s + predict_s`` per task: a task that exceeds it is force-cancelled (its worker is
killed) and recorded as ``failed``, and the matrix goes on. Only the driver writes results.

It is its own module because Ray is an optional dependency (``dynfm[distributed]``, imported only
when this engine runs) and a separate way to execute the runs that
`dynfm.harness.runner.run_benchmark` dispatches to; a task runs its cell and builds its record
with `dynfm.harness.run_cell`, exactly as the local engine does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from dynfm.harness.model_spec import ModelSpec
from dynfm.harness.protocol import DatasetEntry, Protocol
from dynfm.harness.run_cell import make_record, record_of, run_inline, short_traceback
from dynfm.harness.run_data import Cell, DataCache, default_loader, manifest_sha256

_RAY_CACHES: dict[Any, DataCache] = {}


def _ray_task(
    model_spec_str: str,
    name: str,
    protocol: Protocol,
    cell: Cell,
    zero_shot: bool,
    budget: dict[str, Any],
    loader: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """A Ray task: load its data on the worker (cached per worker process), run inline, score."""
    key = None if loader is None else getattr(loader, "__qualname__", repr(loader))
    if key not in _RAY_CACHES:
        _RAY_CACHES[key] = DataCache(loader or default_loader)
    data = _RAY_CACHES[key].run_data(protocol, cell, zero_shot=zero_shot)
    outcome = run_inline(model_spec_str, budget, data, cell.seed, protocol.batch_size, threads=1)
    return record_of(outcome, name=name, protocol=protocol, cell=cell, data=data, why="the run produced no result")


def run_ray(
    model: ModelSpec,
    protocol: Protocol,
    cells: list[Cell],
    *,
    name: str,
    zero_shot: bool,
    address: str | None,
    on_record: Callable[[dict[str, Any]], None],
    on_start: Callable[[Cell], None],
    cache: DataCache,
    num_cpus: int | None = None,
    budget: dict[str, Any] | None = None,
) -> None:
    """Ray tasks, at most one per CPU in flight so that a task's deadline counts from its start."""
    try:
        import ray  # optional dependency (the [distributed] extra), imported only for this engine
    except ImportError as exc:
        raise RuntimeError("--engine ray needs Ray: pip install 'dynfm[distributed]'") from exc
    if not ray.is_initialized():
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
    remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
    custom_loader = None if cache.loader is default_loader else cache.loader  # tests and custom sources only
    limit = protocol.fit_timeout_s + protocol.predict_timeout_s
    queue = list(cells)

    def failed(cell: Cell, error: str) -> dict[str, Any]:
        """The record of a run the worker never reported: it died, or ran past the protocol's limit."""
        return make_record(
            name=name,
            protocol=protocol,
            cell=cell,
            data=None,
            status="failed",
            error=error,
            dataset_sha256=_sha_for(cache, cell.dataset),
        )

    inflight: dict[Any, tuple[Cell, float]] = {}
    while queue or inflight:
        while queue and len(inflight) < slots:
            cell = queue.pop(0)
            on_start(cell)
            ref = remote.remote(model.spec, name, protocol, cell, zero_shot, budget or {}, custom_loader)
            inflight[ref] = (cell, time.monotonic())
        ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
        for ref in ready:
            cell, _t = inflight.pop(ref)
            try:
                rec = ray.get(ref)
            except Exception as exc:  # noqa: BLE001 - a dead worker fails this run only
                rec = failed(cell, f"ray task failed: {short_traceback(exc)}")
            on_record(rec)
        now = time.monotonic()
        for ref, (cell, t0) in list(inflight.items()):
            if now - t0 > limit:
                ray.cancel(ref, force=True)
                inflight.pop(ref)
                why = f"timed out after {limit:g} s (fit_s + predict_s of protocol {protocol.name}, ray)"
                on_record(failed(cell, why))


def _sha_for(cache: DataCache, d: DatasetEntry) -> str | None:
    try:
        return manifest_sha256(cache.split(d, d.test_split), d)
    except Exception:  # noqa: BLE001
        return None
