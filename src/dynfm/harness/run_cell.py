"""One run of the matrix, in whatever process runs it: fit, predict, score, record.

`fit_predict` builds the model, checks it applies, fits it and predicts the test windows in
batches, reporting each phase as an event; `Outcome` collects the events and `record_of` turns
them into the results line (`make_record`, docs/design.md, "Results"). The engines only decide
*where* this runs and enforce the protocol's timeouts: child processes (`dynfm.harness.local_engine`)
or Ray tasks (`dynfm.harness.ray_engine`); both build their records here.

A model that raises, returns the wrong shape or NaN is recorded as ``failed`` with the reason;
the matrix goes on.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import random
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dynfm.harness import metrics, simulation
from dynfm.harness.model_spec import ModelSpec, ModelSpecError, resolve_model
from dynfm.harness.protocol import Protocol
from dynfm.harness.run_data import Cell, RunData
from dynfm.training.cost import counted_flops, cpu_seconds
from dynfm.version import __version__

STATUSES = ("ok", "failed", "not_applicable")
# events of `fit_predict` that a run sends before its final one
PROGRESS_EVENTS = ("fit_done", "simulation")


_HOST_CPU: str | None = None


def cpu_name() -> str:
    global _HOST_CPU
    if _HOST_CPU is None:
        name = ""
        try:
            for line in Path("/proc/cpuinfo").read_text().splitlines():
                if line.lower().startswith("model name"):
                    name = line.split(":", 1)[1].strip()
                    break
        except OSError:
            pass
        _HOST_CPU = f"{name or platform.processor() or platform.machine()} x{os.cpu_count()}"
    return _HOST_CPU


def gpu_name() -> str | None:
    """The GPU a run used — asked only in the process that ran the model (never the parent)."""
    torch = sys.modules.get("torch")
    if torch is None:
        return None
    try:
        if torch.cuda.is_initialized() or torch.cuda.is_available():
            return str(torch.cuda.get_device_name(0))
    except Exception:  # noqa: BLE001 - a broken driver must not fail the run
        return None
    return None


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def count_params(model: Any) -> int | None:
    n = getattr(model, "n_params", None)
    if isinstance(n, (int, np.integer)) and not isinstance(n, bool):
        return int(n)
    params = getattr(model, "parameters", None)
    if callable(params):
        try:
            return int(sum(int(p.numel()) for p in params()))
        except Exception:  # noqa: BLE001
            return None
    return None


def short_traceback(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"[:2000]


def model_fit_info(model: Any) -> dict[str, Any] | None:
    """What the fit ran (optimizer steps planned and run, peak lr, why it stopped), if the model says."""
    info = getattr(model, "fit_info", None)
    if not callable(info):
        return None
    out = info()
    return dict(out) if isinstance(out, dict) and out else None


def fit_predict(
    model_spec: ModelSpec,
    budget: dict[str, Any],
    data: RunData,
    seed: int,
    batch_size: int,
    emit: Callable[..., None],
    threads: int | None = None,
) -> None:
    """Build the model, check it applies, fit, predict in batches; report each phase via ``emit``.

    Events: ``("not_applicable", reason)``, ``("fit_done", fit_s, n_params, fit_info)``,
    ``("result", pred, predict_s, n_params, gpu, checkpoint_sha256)``, ``("error", phase, message)``.
    Runs in the child process (local engine) or inline in a Ray worker.
    """
    phase = "init"
    try:
        torch = sys.modules.get("torch")
        if threads and torch is not None:
            torch.set_num_threads(threads)
        seed_everything(seed)
        model = model_spec.build(budget)
        applies = getattr(model, "applies_to", None)
        if callable(applies) and not applies(dict(data.meta)):
            emit(
                "not_applicable",
                f"{getattr(model, 'name', model_spec.name)}.applies_to returned False "
                f"for {data.meta.get('dataset', 'this dataset')}",
            )
            return
        phase = "fit"
        t0, c0 = time.perf_counter(), cpu_seconds()
        model.fit(data.train, data.val, seed=seed)
        fit_s, fit_cpu = time.perf_counter() - t0, cpu_seconds() - c0
        n_params = count_params(model)
        emit("fit_done", fit_s, n_params, model_fit_info(model), fit_cpu)
        phase = "predict"
        needs_params = bool(getattr(model, "needs_params", False))
        b_total, m, d_x = data.x_future.shape
        out = np.empty((b_total, m, d_x), dtype=np.float32)
        t0, c0 = time.perf_counter(), cpu_seconds()
        for s in range(0, b_total, batch_size):
            e = min(b_total, s + batch_size)
            args = (data.x_ctx[s:e].copy(), data.u_ctx[s:e].copy(), data.u_future[s:e].copy())
            if needs_params and data.sim_extra:
                extra = {k: v[s:e] for k, v in data.sim_extra.items()}
                pred = model.predict(*args, params=data.params[s:e], extra=extra)
            elif needs_params:
                pred = model.predict(*args, params=data.params[s:e])
            else:
                pred = model.predict(*args)
            arr = np.asarray(pred)
            if arr.shape != (e - s, m, d_x):
                raise metrics.PredictionError(
                    f"predict returned shape {tuple(arr.shape)} for a batch of {e - s} windows, "
                    f"expected [B, m, d_x] = [{e - s}, {m}, {d_x}]"
                )
            out[s:e] = metrics.check_prediction(arr, (e - s, m, d_x))
        predict_s, predict_cpu = time.perf_counter() - t0, cpu_seconds() - c0
        if data.simulation is not None:  # the field's free-run simulation of the whole test record
            emit("simulation", simulation.simulate(model.predict, data.simulation, data.x_ctx.shape[1], m))
        ckpt_sha = getattr(model, "checkpoint_sha256", None)
        cost = {"predict_cpu_s": round(predict_cpu, 4), "predict_flops_per_window": predict_flops(model, data)}
        torch = sys.modules.get("torch")
        if torch is not None:
            cost["threads"] = int(torch.get_num_threads())
        emit("result", out, predict_s, count_params(model) or n_params, gpu_name(), ckpt_sha, cost)
    except BaseException as exc:  # noqa: BLE001 - the run fails, the matrix goes on
        emit("error", phase, short_traceback(exc))


def predict_flops(model: Any, data: RunData) -> int | None:
    """FLOPs of predicting one test window: the model's own formula where it gives one
    (``predict_flops_per_window(c, m)``, for numpy models), else torch's count of a one-window
    ``predict`` (after the timed predictions, so the counter's overhead is not timed); ``None`` where
    nothing was counted (a numpy model without a formula)."""
    c, m = data.x_ctx.shape[1], data.x_future.shape[1]
    formula = getattr(model, "predict_flops_per_window", None)
    if callable(formula):
        n = formula(c, m)
        return None if n is None else int(n)
    if "torch" not in sys.modules or getattr(model, "needs_params", False):
        return None
    one = (data.x_ctx[:1].copy(), data.u_ctx[:1].copy(), data.u_future[:1].copy())
    _, flops = counted_flops(lambda: model.predict(*one))
    return flops or None


def cost_block(
    fraction: float, fit_cpu_s: float | None, fit_info: dict[str, Any] | None, predict_cost: dict[str, Any] | None
) -> dict[str, Any]:
    """The record's ``cost`` (docs/protocols.md, "Cost fields"): what the fit and predict ran and cost.

    CPU seconds are measured here, around ``fit`` and the predictions; examples, FLOPs, validation's
    share and ``budget_bound`` come from the model's ``fit_info()``. A zero-shot cell fits nothing."""
    info = fit_info or {}
    val = info.get("val_cpu_seconds")
    zero = float(fraction) == 0.0
    out: dict[str, Any] = {
        "fit_cpu_s": None if fit_cpu_s is None else round(float(fit_cpu_s), 4),
        "fit_val_cpu_s": 0.0 if zero else val,
        "fit_train_cpu_s": None
        if fit_cpu_s is None or (val is None and not zero)
        else round(float(fit_cpu_s) - float(val or 0.0), 4),
        "fit_examples": 0 if zero else info.get("examples"),
        "fit_examples_unit": info.get("examples_unit"),
        "fit_flops": 0 if zero else info.get("flops"),
        "budget_bound": None if zero else info.get("budget_bound"),
    }
    out.update(predict_cost or {})
    return out


def _round_list(a: np.ndarray) -> list:
    return np.vectorize(lambda v: float(f"{v:.6g}"), otypes=[float])(np.asarray(a, dtype=np.float64)).tolist()


def make_record(
    *,
    name: str,
    protocol: Protocol,
    cell: Cell,
    data: RunData | None,
    status: str,
    error: str | None = None,
    fit_s: float | None = None,
    predict_s: float | None = None,
    n_params: int | None = None,
    pred: np.ndarray | None = None,
    gpu: str | None = None,
    dataset_sha256: str | None = None,
) -> dict[str, Any]:
    """A results line as docs/design.md, "Results", defines it (plus provenance the leaderboard uses)."""
    d = cell.dataset
    rec: dict[str, Any] = {
        "model": name,
        "dataset": d.id,
        "preset": d.preset,
        "dataset_sha256": dataset_sha256 if data is None else data.dataset_sha256,
        "protocol": protocol.name,
        "protocol_sha256": protocol.sha256,
        "fraction": float(cell.fraction),
        "repeat": int(cell.repeat),
        "seed": int(cell.seed),
        "c": protocol.c,
        "m": protocol.m,
        "n_test": None if data is None else int(data.x_future.shape[0]),
        "mse": None,
        "nmse": None,
        "mse_per_step": None,
        "fit_seconds": None if fit_s is None else round(float(fit_s), 4),
        "predict_seconds": None if predict_s is None else round(float(predict_s), 4),
        "n_params": n_params,
        "status": status,
        "error": error,
        "dynfm_version": __version__,
        "host": cpu_name() + (f" + {gpu}" if gpu else ""),
        "finished_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    if d.transfer:  # only transfer records carry these, so every other record keeps its fields
        rec["train_dataset"] = d.train_id
        rec["train_preset"] = d.train_preset
        rec["train_dataset_sha256"] = None if data is None else data.train_dataset_sha256
    if status == "ok" and pred is not None and data is not None:
        try:
            sc = metrics.score(pred, data.x_future, data.x_std)
        except metrics.PredictionError as exc:
            rec.update(status="failed", error=f"PredictionError: {exc}")
            return rec
        if not all(np.isfinite([sc["mse"], sc["nmse"], *sc["mse_per_step"]])):
            rec.update(status="failed", error="the prediction diverged: its MSE overflows to inf")
            return rec
        rec.update(sc)
        w = protocol.example_window
        # A window of a recording is the upstream lab's data: results (which get committed and
        # published) never carry one. Generated datasets keep their example for the plots.
        recorded = data.meta.get("source") == "recorded"
        if cell.repeat == 0 and not recorded and 0 <= w < data.x_future.shape[0]:
            rec["example"] = {
                "window": w,
                "x_ctx": _round_list(data.x_ctx[w]),
                "x_true": _round_list(data.x_future[w]),
                "x_pred": _round_list(pred[w]),
                "u": _round_list(np.concatenate([data.u_ctx[w], data.u_future[w]])),
            }
    return rec


@dataclass
class Outcome:
    """What a run reported, event by event (`fit_predict`'s ``emit``): the fit's time, size and info,
    then its final event (``result``, ``error``, ``not_applicable``; ``None`` if it never came)."""

    fit_s: float | None = None
    n_params: int | None = None
    fit_info: dict[str, Any] | None = None
    fit_cpu_s: float | None = None
    simulation: dict[str, Any] | None = None  # what `simulation.simulate` returned in the model's process
    final: tuple | None = None

    def add(self, *event: Any) -> None:
        """Record one event of `fit_predict`."""
        if event[0] == "fit_done":
            self.fit_s, self.n_params = event[1], event[2]
            self.fit_info = event[3] if len(event) > 3 else None
            self.fit_cpu_s = event[4] if len(event) > 4 else None
        elif event[0] == "simulation":
            self.simulation = event[1]
        else:
            self.final = event


def record_of(
    outcome: Outcome, *, name: str, protocol: Protocol, cell: Cell, data: RunData, why: str | None = None
) -> dict[str, Any]:
    """The results record of a run from what it reported; ``why`` is the error if it reported no end."""
    common = dict(name=name, protocol=protocol, cell=cell, data=data)
    msg = outcome.final
    if msg is None:
        return make_record(**common, status="failed", error=why, fit_s=outcome.fit_s, n_params=outcome.n_params)
    kind = msg[0]
    if kind == "not_applicable":
        return make_record(**common, status="not_applicable", error=msg[1])
    if kind == "error":
        return make_record(
            **common, status="failed", error=f"{msg[1]}: {msg[2]}", fit_s=outcome.fit_s, n_params=outcome.n_params
        )
    _, pred, predict_s, n_params, gpu, ckpt_sha = msg[:6]
    predict_cost = msg[6] if len(msg) > 6 else None
    rec = make_record(
        **common, status="ok", fit_s=outcome.fit_s, predict_s=predict_s, n_params=n_params, pred=pred, gpu=gpu
    )
    if isinstance(ckpt_sha, str) and ckpt_sha:
        rec["checkpoint_sha256"] = ckpt_sha  # the pretrained weights the run used (or started from)
    if outcome.fit_info:
        rec["fit"] = outcome.fit_info  # steps planned and run, peak lr, what stopped the fit
    if data.simulation_truth is not None and cell.dataset.simulation is not None:
        unit, scale = cell.dataset.simulation
        rec["simulation"] = simulation.score(outcome.simulation, data.simulation_truth, protocol.c, unit, scale)
    if rec["status"] == "ok":
        rec["cost"] = cost_block(cell.fraction, outcome.fit_cpu_s, outcome.fit_info, predict_cost)
    return rec


def run_inline(
    model_spec: str, budget: dict[str, Any], data: RunData, seed: int, batch_size: int, threads: int | None = None
) -> Outcome:
    """Resolve the model and run it in this process (a Ray worker is a process of its own already)."""
    outcome = Outcome()
    try:
        spec = resolve_model(model_spec)
    except ModelSpecError as exc:
        outcome.add("error", "init", str(exc))
    else:
        fit_predict(spec, budget, data, seed, batch_size, outcome.add, threads=threads)
    return outcome
