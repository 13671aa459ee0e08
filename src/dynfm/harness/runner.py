"""The benchmark runner: model × dataset × fraction × repeat, one JSON line per run.

How a run is executed, and why:

* **Data.** Repeat ``r`` of fraction ``f`` trains on the manifest's subset ``(f, r)`` —
  ``dynfm.load_dataset(spec, "train", fraction=f, repeat=r)`` — with seed ``protocol.seed + r``,
  so a rerun anywhere sees the same ids and the same seed. ``fit`` gets that subset and the
  validation split; ``predict`` gets only the test windows' context states, context actions and
  future actions (in batches of ``batch_size``), never a test state after the context. A
  zero-shot model runs at fraction 0 and its ``fit`` gets empty sets (stats and card kept).
* **Isolation and timeouts.** With ``--engine local`` each run's ``fit`` and ``predict`` execute
  in a child process (``fork`` where the platform has it, so the loaded data is shared, not
  copied); the parent enforces ``timeouts.fit_s`` and ``timeouts.predict_s`` separately and kills
  a child that exceeds them. A thread cannot be killed, so a hanging model in a thread would
  hang the matrix; a process can. A model that raises, hangs, dies, returns the wrong shape or
  NaN is recorded as ``failed`` with the reason and the matrix goes on. ``--workers N`` runs N
  such children at once. The parent never initializes CUDA, so children can.
* **Ray.** ``--engine ray`` sends each run as a Ray task instead: `dynfm.harness.ray_engine`.
* **Results.** Only the parent writes, one fsynced line per run, into a folder it holds a lock
  on; runs already recorded are skipped and a cut last line is repaired before resuming:
  `dynfm.harness.results_file`.
* **Transfer.** A protocol entry with ``train_on`` trains and validates on one dataset and tests
  on another (`dynfm.harness.protocol`); its records add ``train_dataset``, ``train_preset`` and
  ``train_dataset_sha256`` beside ``dataset`` / ``dataset_sha256`` (the test side), so records of
  other protocols keep their exact fields. The pair's schemas are compared before anything is
  written: the definitions first (`check_datasets`), then the loaded data (dimensions, sample time).

What ``--model`` may name and how it is checked before any run starts is
`dynfm.harness.model_spec`. The names of those modules are re-exported here, so that
``from dynfm.harness.runner import ResultsFile, resolve_model, ...`` keeps working.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import multiprocessing as mp
import os
import platform
import random
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import wait as mp_wait
from pathlib import Path
from typing import Any

import numpy as np

from dynfm import __version__
from dynfm.harness import metrics
from dynfm.harness.model_spec import (  # noqa: F401 - re-exported
    BUILTIN_KINDS,
    BUILTIN_PRETRAINING,
    BUILTINS,
    ModelSpec,
    ModelSpecError,
    filter_kwargs,
    resolve_model,
)
from dynfm.harness.protocol import DatasetEntry, Protocol, ProtocolError, check_datasets
from dynfm.harness.results_file import (  # noqa: F401 - re-exported
    LOCK_FILE,
    RESULTS_FILE,
    FolderLock,
    ResultsFile,
    RunnerLocked,
    run_key,
)
from dynfm.harness.submission import FILENAME as SUBMISSION_FILE
from dynfm.harness.submission import Submission, load_submission

STATUSES = ("ok", "failed", "not_applicable")


# ====================================================================== host and data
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


@dataclass
class Cell:
    """One run of the matrix."""

    dataset: DatasetEntry
    fraction: float
    repeat: int
    seed: int

    @property
    def label(self) -> str:
        return f"{self.dataset.key} f={self.fraction:g} r={self.repeat}"


SIM_EXTRA = ("f_support", "f_alpha", "d_x")  # simulator columns besides params (RKHS corpora)


@dataclass
class RunData:
    """What one run needs: the training subset, validation, the test inputs and (parent only) truth."""

    train: Any
    val: Any
    x_ctx: np.ndarray
    u_ctx: np.ndarray
    u_future: np.ndarray
    x_future: np.ndarray
    params: list[str] | None
    meta: dict[str, Any]
    x_std: list[float]
    dataset_sha256: str | None
    # per-window columns a simulator needs besides ``params`` (the RKHS corpora's function arrays);
    # handed only to ``needs_params`` reference models, like ``params``
    sim_extra: dict[str, Any] | None = None
    # transfer entries: the manifest of the dataset trained on (``dataset_sha256`` is the test side)
    train_dataset_sha256: str | None = None


def _load(spec: str, split: str, **kw: Any) -> Any:
    import dynfm

    loader = getattr(dynfm, "load_dataset", None)
    if loader is None:  # the data layer keeps it in dynfm.data.api
        from dynfm.data.api import load_dataset as loader
    return loader(spec, split=split, **kw)


def manifest_sha256(ts: Any, d: DatasetEntry) -> str | None:
    """sha256 of the manifest.json the data came from (the loader puts it in the set's meta)."""
    sha = (getattr(ts, "meta", {}) or {}).get("manifest_sha256")
    if sha:
        return str(sha)
    return current_dataset_sha256(d.id, d.preset)


def current_dataset_sha256(spec: str, preset: str | None) -> str | None:
    """sha256 of the current manifest of a dataset; None if unknown.

    For a published version that is its ``datasets/<id>/vN/manifest.json`` (what every user's
    build must reproduce); for a preset, which is never published, the locally built manifest.
    """
    import hashlib

    from dynfm.data import api, registry

    if not preset:
        try:
            path = registry.resolve(spec).published_manifest
            if path.exists():
                return hashlib.sha256(path.read_bytes()).hexdigest()
        except (FileNotFoundError, KeyError, ValueError):
            return None
    try:
        return str(api.open_manifest(spec, preset=preset, build=False, progress=False).sha256)
    except (FileNotFoundError, KeyError, ValueError):
        return None


class DataCache:
    """Per-process cache of test and validation splits (loaded once per dataset)."""

    def __init__(self, loader: Callable[..., Any] = _load, progress: bool = False) -> None:
        self.loader = loader
        self.progress = progress
        self._splits: dict[tuple, Any] = {}
        self._manifests: dict[str, Any] = {}

    def _kw(self, d: DatasetEntry) -> dict[str, Any]:
        kw: dict[str, Any] = {"preset": d.preset} if d.preset else {}
        if self.loader is _load:
            kw["progress"] = self.progress
        return kw

    def split(self, d: DatasetEntry, split: str) -> Any:
        key = (d.key, split)
        if key not in self._splits:
            self._splits[key] = self.loader(d.id, split, **self._kw(d))
        return self._splits[key]

    def train_subset(self, d: DatasetEntry, fraction: float, repeat: int) -> Any:
        """Training subset ``(fraction, repeat)`` of the manifest.

        With the real data layer this is what ``load_dataset(spec, "train", fraction=, repeat=)``
        returns — the pool's rows with the manifest's ids for ``(fraction, repeat)`` — but the pool
        and the manifest are read once per dataset instead of once per run (resolving a recorded
        dataset's definition alone can take a second). A test checks the two agree.
        """
        d = d.train_source  # a transfer entry trains on another dataset
        if d.train_split != "train":  # a custom train split (e.g. few-shot) is used whole
            ts = self.split(d, d.train_split).subset(list(range(len(self.split(d, d.train_split)))))
            ts.meta.update(split=d.train_split, fraction=1.0, repeat=int(repeat))
            return ts
        if self.loader is not _load:
            return self.loader(d.id, "train", fraction=fraction, repeat=repeat, **self._kw(d))
        try:
            from dynfm.data.api import open_manifest
        except ImportError:
            return self.loader(d.id, "train", fraction=fraction, repeat=repeat, **self._kw(d))
        if d.key not in self._manifests:
            self._manifests[d.key] = open_manifest(d.id, preset=d.preset, progress=self.progress)
        ids = self._manifests[d.key].fraction_ids(fraction, repeat)
        ts = self.split(d, "train").select_ids(ids)
        ts.meta.update(fraction=float(fraction), repeat=int(repeat))
        return ts

    def run_data(self, protocol: Protocol, cell: Cell, *, zero_shot: bool) -> RunData:
        d = cell.dataset
        test = self.split(d, d.test_split)
        if zero_shot or cell.fraction == 0:
            # empty sets that keep the stats and the card: a test-only dataset has no val split
            train = test.subset([])
            train.meta["split"] = "train"
            val_fit = test.subset([])
            val_fit.meta["split"] = "val"
        else:
            train = self.train_subset(d, cell.fraction, cell.repeat)
            val_fit = self.split(d.train_source, d.val_split)
        train_sha = None
        if d.transfer:
            src = d.train_source
            train_sha = manifest_sha256(train, src) if len(train) else current_dataset_sha256(src.id, src.preset)
        x_ctx, u_ctx, u_fut, x_fut = test.windows(protocol.c, protocol.m)
        n = len(test) if d.max_test_windows is None else min(len(test), d.max_test_windows)
        stats = getattr(test, "stats", None) or {}
        x_std = stats.get("x_std") or np.asarray(test.x, dtype=np.float64).reshape(-1, test.d_x).std(0).tolist()
        return RunData(
            train=train,
            val=val_fit,
            x_ctx=np.ascontiguousarray(x_ctx[:n]),
            u_ctx=np.ascontiguousarray(u_ctx[:n]),
            u_future=np.ascontiguousarray(u_fut[:n]),
            x_future=np.ascontiguousarray(x_fut[:n]),
            params=list(test.params[:n]),
            sim_extra={k: v[:n] for k, v in (getattr(test, "extra", {}) or {}).items() if k in SIM_EXTRA} or None,
            meta=dict(getattr(test, "meta", {}) or {}),
            x_std=list(x_std),
            dataset_sha256=manifest_sha256(test, d),
            train_dataset_sha256=train_sha,
        )

    def check_transfer(self, protocol: Protocol, d: DatasetEntry) -> None:
        """The loaded sides of a transfer entry agree in d_x, d_u and (within tolerance) sample time.

        The definitions were compared by `check_datasets`; this catches what only the data says: a
        recorded rig's sample time is measured, not stated."""
        from dynfm.harness.protocol import check_dt

        test = self.split(d, d.test_split)
        src = d.train_source
        train = self.split(src, src.train_split)
        i = protocol.datasets.index(d)
        for what, a, b in (("d_x", train.x.shape[-1], test.x.shape[-1]), ("d_u", train.u.shape[-1], test.u.shape[-1])):
            if a != b:
                raise ProtocolError(
                    f"{protocol.path}: field 'datasets[{i}].train_on': {src.key} has {what} = {a} but {d.key} has "
                    f"{what} = {b}; a transfer pair must share its state and action dimensions"
                )
        dt_a = float(np.median(np.asarray(train.dt, dtype=np.float64))) if len(train) else float("nan")
        dt_b = float(np.median(np.asarray(test.dt, dtype=np.float64))) if len(test) else float("nan")
        check_dt(protocol, d, dt_a, dt_b, f"median of the dt column of split {src.train_split} and {d.test_split}")


# ====================================================================== one run
def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def _count_params(model: Any) -> int | None:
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


def _short_tb(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"[:2000]


def _fit_info(model: Any) -> dict[str, Any] | None:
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
        _seed_everything(seed)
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
        t0 = time.perf_counter()
        model.fit(data.train, data.val, seed=seed)
        fit_s = time.perf_counter() - t0
        n_params = _count_params(model)
        emit("fit_done", fit_s, n_params, _fit_info(model))
        phase = "predict"
        needs_params = bool(getattr(model, "needs_params", False))
        b_total, m, d_x = data.x_future.shape
        out = np.empty((b_total, m, d_x), dtype=np.float32)
        t0 = time.perf_counter()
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
        predict_s = time.perf_counter() - t0
        ckpt_sha = getattr(model, "checkpoint_sha256", None)
        emit("result", out, predict_s, _count_params(model) or n_params, gpu_name(), ckpt_sha)
    except BaseException as exc:  # noqa: BLE001 - the run fails, the matrix goes on
        emit("error", phase, _short_tb(exc))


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
        conn.send(("error", "init", _short_tb(exc)))
        return

    def emit(*msg: Any) -> None:
        conn.send(msg)

    fit_predict(spec, budget, data, seed, batch_size, emit, threads)
    conn.close()


# ====================================================================== records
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
    """A results line as DESIGN.md "Results" defines it (plus provenance the leaderboard uses)."""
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


# ====================================================================== engines
@dataclass
class _Job:
    cell: Cell
    data: RunData
    proc: Any
    conn: Any
    deadline: float
    phase: str = "fit"
    fit_s: float | None = None
    n_params: int | None = None
    t_start: float = 0.0
    fit_info: dict[str, Any] | None = None


def _mp_context() -> Any:
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def _finish_job(
    job: _Job, msg: tuple | None, *, name: str, protocol: Protocol, why: str | None = None
) -> dict[str, Any]:
    common = dict(name=name, protocol=protocol, cell=job.cell, data=job.data)
    if msg is None:
        return make_record(**common, status="failed", error=why, fit_s=job.fit_s, n_params=job.n_params)
    kind = msg[0]
    if kind == "not_applicable":
        return make_record(**common, status="not_applicable", error=msg[1])
    if kind == "error":
        return make_record(
            **common, status="failed", error=f"{msg[1]}: {msg[2]}", fit_s=job.fit_s, n_params=job.n_params
        )
    _, pred, predict_s, n_params, gpu, ckpt_sha = msg
    rec = make_record(
        **common, status="ok", fit_s=job.fit_s, predict_s=predict_s, n_params=n_params, pred=pred, gpu=gpu
    )
    if isinstance(ckpt_sha, str) and ckpt_sha:
        rec["checkpoint_sha256"] = ckpt_sha  # the pretrained weights the run used (or started from)
    if job.fit_info:
        rec["fit"] = job.fit_info  # steps planned and run, peak lr, what stopped the fit
    return rec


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
) -> None:
    """N child processes at a time; each run's fit and predict are killed at their deadlines."""
    ctx = _mp_context()
    pass_spec = model if ctx.get_start_method() == "fork" else None
    threads = max(1, (os.cpu_count() or 1) // max(1, workers))
    queue = list(cells)
    running: list[_Job] = []
    try:
        while queue or running:
            while queue and len(running) < workers:
                cell = queue.pop(0)
                on_start(cell)
                data = cache.run_data(protocol, cell, zero_shot=zero_shot)
                # the child gets the shape of the truth, never its values (a zero-stride NaN view)
                blind = dataclasses.replace(data, x_future=np.broadcast_to(np.float32(np.nan), data.x_future.shape))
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
                done_msg: tuple | None = None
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
                        if msg[0] == "fit_done":
                            job.fit_s, job.n_params = msg[1], msg[2]
                            job.fit_info = msg[3] if len(msg) > 3 else None
                            job.phase = "predict"
                            job.deadline = now + protocol.predict_timeout_s
                        else:
                            done_msg, finished = msg, True
                elif now >= job.deadline:
                    limit = protocol.fit_timeout_s if job.phase == "fit" else protocol.predict_timeout_s
                    why = (
                        f"{job.phase}: timed out after {limit:g} s (timeouts.{job.phase}_s of protocol {protocol.name})"
                    )
                    finished = True
                if finished:
                    _stop(job)
                    running.remove(job)
                    on_record(_finish_job(job, done_msg, name=name, protocol=protocol, why=why))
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


# ====================================================================== the matrix
@dataclass
class RunSummary:
    folder: Path
    total: int
    skipped: int
    counts: dict[str, int]
    repaired_bytes: int
    seconds: float
    # "dataset f=… r=…: error" of every run of this protocol whose record says failed, new or old:
    # a rerun that skips them must say so, not "nothing new" with exit 0
    failed: list[str] = dataclasses.field(default_factory=list)
    retry: str = ""  # the command that reruns them
    note: str = ""  # e.g. the n_params written into submission.yaml

    def __str__(self) -> str:
        c = ", ".join(f"{v} {k}" for k, v in self.counts.items() if v) or "nothing new"
        rep = f"; repaired a cut last line ({self.repaired_bytes} bytes)" if self.repaired_bytes else ""
        out = (
            f"{self.folder / RESULTS_FILE}: {self.total} runs in the matrix, {self.skipped} already done, "
            f"{c} in {self.seconds:.1f} s{rep}"
        )
        if self.failed:
            more = f"; … and {len(self.failed) - 5} more" if len(self.failed) > 5 else ""
            shown = "; ".join(self.failed[:5]) + more
            out += f"\n  {len(self.failed)} run(s) failed: {shown}\n  retry them after a fix: {self.retry}"
        if self.note:
            out += f"\n  {self.note}"
        return out


def _protocol_arg(protocol: Protocol) -> str:
    """What to pass as ``--protocol`` to get this protocol again: its name if that finds its file, else its path."""
    from dynfm.harness.protocol import find_protocol

    try:
        if Path(find_protocol(protocol.name)).resolve() == Path(protocol.path).resolve():
            return protocol.name
    except (FileNotFoundError, OSError):
        pass
    return protocol.path or protocol.name


def _failed_runs(records: list[dict[str, Any]], protocol: str) -> list[str]:
    return [
        f"{r.get('dataset')}{'+' + r['preset'] if r.get('preset') else ''} f={float(r.get('fraction', 0)):g} "
        f"r={r.get('repeat')}: {r.get('error')}"
        for r in records
        if r.get("protocol") == protocol and r.get("status") == "failed"
    ]


def _fill_n_params(folder: Path, sub: Submission, records: list[dict[str, Any]]) -> str:
    """Write the records' parameter count into ``submission.yaml`` when it says null; returns a note.

    The count is measured by the runs (``n_params`` of every ok record); a submission that says
    null while its records say 24 misleads a reader of the folder. A value the user wrote is kept,
    and a disagreement with the records is reported, not overwritten."""
    counts = {r.get("n_params") for r in records if r.get("status") == "ok" and isinstance(r.get("n_params"), int)}
    if len(counts) != 1:
        return ""
    (n,) = counts
    if sub.n_params is None:
        sub.n_params = int(n)
        sub.save(folder / SUBMISSION_FILE)
        return f"{folder / SUBMISSION_FILE}: n_params: {n} (from the records)"
    if sub.n_params != n:
        return f"{folder / SUBMISSION_FILE}: field 'n_params' is {sub.n_params} but the records count {n} parameters"
    return ""


def prepare_submission(
    folder: Path, model: ModelSpec, *, name: str, kind: str | None, overrides: dict[str, Any]
) -> Submission:
    """Use the folder's submission.yaml if there is one (validated), else write it from defaults."""
    path = folder / SUBMISSION_FILE
    if path.exists():
        sub = load_submission(path)
        if sub.name != name:
            raise ValueError(f"{path}: field 'name' is {sub.name!r} but the results folder is for {name!r}")
        if kind and kind != sub.kind:
            raise ValueError(f"{path}: field 'kind' is {sub.kind!r} but --kind {kind} was given; edit one of them")
        return sub
    from dynfm.harness.submission import parse_submission

    raw = {
        "name": name,
        "kind": kind or model.kind,
        "pretraining_data": overrides.get("pretraining_data", model.pretraining_data),
        "trained_on_eval_data": bool(overrides.get("trained_on_eval_data", False)),
        "n_params": None,
        "code": overrides.get("code") or (model.spec if not model.builtin else f"dynfm built-in `{model.spec}`"),
        "notes": overrides.get("notes", ""),
    }
    sub = parse_submission(raw, str(path))
    sub.save(path)
    return sub


def run_benchmark(
    model_spec: str,
    protocol: Protocol,
    *,
    results_dir: str | Path = "leaderboard/results",
    name: str | None = None,
    kind: str | None = None,
    datasets: list[str] | None = None,
    engine: str = "local",
    workers: int = 1,
    address: str | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    submission_overrides: dict[str, Any] | None = None,
    loader: Callable[..., Any] | None = None,
    ray_num_cpus: int | None = None,
    device: str | None = None,
) -> RunSummary:
    """Run (or resume) the protocol's matrix for one model; returns what was done.

    ``loader(spec, split, **kw)`` replaces ``dynfm.load_dataset`` (tests, custom data sources).
    """
    t_begin = time.monotonic()
    model = resolve_model(model_spec)
    name = name or model.name
    budget = model.budget(protocol, name, device)
    if loader is None:  # the real data layer: every dataset defined, transfer pairs of one schema
        check_datasets(protocol)
    cache = DataCache(loader or _load, progress=progress)
    for d in protocol.datasets:  # what only the data says (measured sample times), before anything is written
        if d.transfer and (not datasets or {d.key, d.id, d.id.split("@")[0]} & set(datasets)):
            cache.check_transfer(protocol, d)
    folder = Path(results_dir) / name
    folder.mkdir(parents=True, exist_ok=True)
    with FolderLock(folder):
        sub = prepare_submission(folder, model, name=name, kind=kind, overrides=submission_overrides or {})
        zero_shot = model.zero_shot(sub.kind)
        rf = ResultsFile(folder / RESULTS_FILE)
        repaired = rf.repair()
        records = rf.read()
        for i, r in enumerate(records, 1):
            if r.get("protocol") == protocol.name and r.get("protocol_sha256") != protocol.sha256:
                raise ValueError(
                    f"{rf.path}: line {i} was run under protocol {protocol.name} with hash {r.get('protocol_sha256')}, "
                    f"but {protocol.path} now hashes to {protocol.sha256}; scores of different protocol versions "
                    "are not comparable: move the old results away or use another --results-dir"
                )
        if retry_failed and any(r.get("status") == "failed" for r in records):
            records = [r for r in records if r.get("status") != "failed"]
            rf.rewrite(records)
        done = {run_key(r) for r in records}
        cells = [Cell(d, f, r, protocol.seed + r) for d, f, r in protocol.cells(zero_shot, datasets)]
        if datasets and not cells:
            raise KeyError(
                f"--datasets {datasets}: none of them is in protocol {protocol.name} "
                f"({', '.join(d.key for d in protocol.datasets)})"
            )
        pending = [
            c
            for c in cells
            if (protocol.name, name, c.dataset.id, c.dataset.preset, round(c.fraction, 6), c.repeat) not in done
        ]
        counts = dict.fromkeys(STATUSES, 0)
        # load (and build where missing) every test and validation split before the bar starts
        for c in pending:  # a missing fraction or repeat in a manifest is an error now, not mid-matrix
            cache.split(c.dataset, c.dataset.test_split)
            if c.fraction > 0:
                cache.split(c.dataset.train_source, c.dataset.val_split)
                cache.train_subset(c.dataset, c.fraction, c.repeat)
        # records of this protocol computed on another build of a dataset must not be mixed in
        entries = {(d.id, d.preset): d for d in protocol.datasets}
        for i, r in enumerate(records, 1):
            d = entries.get((r.get("dataset"), r.get("preset")))
            if r.get("protocol") != protocol.name or d is None or not r.get("dataset_sha256"):
                continue
            current = manifest_sha256(cache.split(d, d.test_split), d)
            if current and r["dataset_sha256"] != current:
                raise ValueError(
                    f"{rf.path}: line {i} was computed on {d.key} with manifest sha256 {r['dataset_sha256']}, "
                    f"but the current manifest has sha256 {current}; scores on different builds are not "
                    "comparable: move the old results away or use another --results-dir"
                )
            src = d.train_source
            trained = current_dataset_sha256(src.id, src.preset) if d.transfer else None
            if trained and r.get("train_dataset_sha256") and r["train_dataset_sha256"] != trained:
                raise ValueError(
                    f"{rf.path}: line {i} was trained on {src.key} with manifest sha256 {r['train_dataset_sha256']}, "
                    f"but its current manifest has sha256 {trained}; move the old results away or use another "
                    "--results-dir"
                )

        bar = None
        if progress and pending:
            from tqdm import tqdm

            tqdm.monitor_interval = 0  # no monitor thread: the runner forks
            bar = tqdm(total=len(pending), desc=f"{name} [{protocol.name}]", unit="run", dynamic_ncols=True)

        def on_start(cell: Cell) -> None:
            if bar is not None:
                bar.set_postfix_str(cell.label, refresh=True)

        def on_record(rec: dict[str, Any]) -> None:
            rf.append(rec)
            counts[rec["status"]] = counts.get(rec["status"], 0) + 1
            if bar is not None:
                bar.update(1)
                if rec["status"] == "failed":
                    bar.write(
                        f"failed: {name} {rec['dataset']} f={rec['fraction']:g} r={rec['repeat']}: {rec['error']}"
                    )

        try:
            if not pending:
                pass
            elif engine == "local":
                run_local(
                    model,
                    protocol,
                    pending,
                    name=name,
                    zero_shot=zero_shot,
                    workers=max(1, workers),
                    on_record=on_record,
                    on_start=on_start,
                    cache=cache,
                    budget=budget,
                )
            elif engine == "ray":
                from dynfm.harness.ray_engine import run_ray

                run_ray(
                    model,
                    protocol,
                    pending,
                    name=name,
                    zero_shot=zero_shot,
                    address=address,
                    on_record=on_record,
                    on_start=on_start,
                    cache=cache,
                    num_cpus=ray_num_cpus,
                    budget=budget,
                )
            else:
                raise ValueError(f"--engine {engine!r}: expected local or ray")
        finally:
            if bar is not None:
                bar.close()
        final = rf.read()
        failed = _failed_runs(final, protocol.name)
        retry = f"dynfm bench run --model {model_spec} --protocol {_protocol_arg(protocol)}" + (
            f" --name {name}" if name != model.name else ""
        ) + (f" --results-dir {results_dir}" if str(results_dir) != "leaderboard/results" else "") + " --retry-failed"
        return RunSummary(
            folder=folder,
            total=len(cells),
            skipped=len(cells) - len(pending),
            counts=counts,
            repaired_bytes=repaired,
            seconds=time.monotonic() - t_begin,
            failed=failed,
            retry=retry,
            note=_fill_n_params(folder, sub, [r for r in final if r.get("model") == name]),
        )


def __getattr__(name: str) -> Any:
    """``runner.run_ray`` and ``runner._ray_task``, re-exported lazily from `dynfm.harness.ray_engine`.

    Lazily because that module imports this one (the engine runs the runs defined here).
    """
    if name in ("run_ray", "_ray_task"):
        from dynfm.harness import ray_engine

        return getattr(ray_engine, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
