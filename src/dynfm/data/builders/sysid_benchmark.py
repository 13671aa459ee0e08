"""Builder ``sysid-benchmark``: one input–output recording of system identification's benchmarks, cut by index.

The field's standard recordings (nonlinearbenchmark.org: Silverbox, Cascaded Tanks, …) are not a
set of runs but one or two long records, and the benchmark itself says which stretch is for
estimation and which is the test record. So a split here is a *stretch of samples* of one file's
columns, named in the config, never a seeded choice of runs::

    generator:
      dt: 0.0016384                 # s, the benchmark's sample time
      dt_column: Ts                 # optional: a column whose first value states the sample time
      stride: 32
    splits:
      by: sample-range
      train: {file: SNLS80mV.csv, input: V1, output: V2, start: 40700, stop: 121072}
      val:   {file: SNLS80mV.csv, input: V1, output: V2, start: 121072}
      test:  {file: SNLS80mV.csv, input: V1, output: V2, start: 0, stop: 40700, cover_end: true}

The measured output is the state (``d_x = 1``: the state of the system must be inferred from the
context) and the input the action. Each record is cut into windows of ``L`` samples with
``stride``; ``cover_end: true`` adds one window ending on the record's last sample when the grid
stops short of it, so that the windows of the test record cover it whole (the free-run simulation
metric, `dynfm.harness.simulation`, reassembles the record from them by ``start_index``).

Errors name the file and the column: a missing column, a non-numeric or empty cell inside a used
stretch, a stretch outside the file, or a stated sample time (``dt_column``) other than ``dt``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from dynfm.data.builders import SPLITS, BuildContext, ShardData, ShardSpec, register_builder
from dynfm.data.builders.recordings_read import RefusedFile, Table, read_csv
from dynfm.data.trajectory import DataError

RECORD_FIELDS = {"file", "input", "output", "start", "stop", "cover_end"}
GENERATOR_FIELDS = {"dt", "dt_column", "stride", "params"}


def _generator(cfg: dict[str, Any]) -> dict[str, Any]:
    gen = cfg.get("generator")
    if not isinstance(gen, dict):
        raise DataError(f"config {cfg.get('id', '?')}: missing 'generator' section")
    unknown = sorted(set(gen) - GENERATOR_FIELDS)
    if unknown:
        raise DataError(f"config generator: unknown field(s) {unknown}; known: {sorted(GENERATOR_FIELDS)}")
    dt = gen.get("dt")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not dt > 0:
        raise DataError(f"config generator.dt: the benchmark's sample time in seconds (> 0), got {dt!r}")
    stride = gen.get("stride", 32)
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise DataError(f"config generator.stride: a positive integer, got {stride!r}")
    return gen


def _records(cfg: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The ``splits`` section: ``by: sample-range`` and one stretch of one file per split."""
    sp = cfg.get("splits")
    if not isinstance(sp, dict) or sp.get("by") != "sample-range":
        raise DataError(f"config splits.by: 'sample-range' for builder sysid-benchmark, got {sp!r}")
    records = {k: v for k, v in sp.items() if k != "by"}
    if not records:
        raise DataError("config splits: at least one split {file, input, output, start, stop}")
    for split, rec in records.items():
        where = f"config splits.{split}"
        if split not in SPLITS:
            raise DataError(f"{where}: unknown split; known: {list(SPLITS)}")
        if not isinstance(rec, dict):
            raise DataError(f"{where}: a mapping {{file, input, output, start, stop}}, got {rec!r}")
        bad = sorted(set(rec) - RECORD_FIELDS)
        if bad:
            raise DataError(f"{where}: unknown field(s) {bad}; known: {sorted(RECORD_FIELDS)}")
        for key in ("file", "input", "output"):
            if not isinstance(rec.get(key), str) or not rec[key]:
                raise DataError(f"{where}.{key}: a file or column name is required, got {rec.get(key)!r}")
        for key in ("start", "stop"):
            v = rec.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                raise DataError(f"{where}.{key}: a non-negative sample index, got {v!r}")
    return records


def _upstream(cfg: dict[str, Any], name: str) -> dict[str, Any]:
    for e in cfg.get("upstream") or []:
        if isinstance(e, dict) and e.get("path") == name:
            if not isinstance(e.get("url"), str) or not isinstance(e.get("sha256"), str):
                raise DataError(f"config upstream ({name}): needs 'url' and 'sha256'")
            return e
    raise DataError(f"config splits: file {name!r} is not listed in 'upstream'")


def _column(table: Table, name: str, role: str) -> np.ndarray:
    if name not in table.columns:
        known = [c for c in table.columns if c]
        raise DataError(f"{table.source}: column {name!r} ({role}) is missing; the file has {known}")
    return table.columns[name]


def check_dt_column(table: Table, column: str, dt: float) -> None:
    """The sample time the file states (first value of ``column``) equals the benchmark's ``dt``."""
    values = _column(table, column, "sample time")
    stated = values[np.isfinite(values)]
    if stated.size == 0:
        raise DataError(f"{table.source}: column {column!r} (sample time) holds no value")
    if not math.isclose(float(stated[0]), dt, rel_tol=1e-9):
        raise DataError(
            f"{table.source}: column {column!r} states a sample time of {float(stated[0]):g} s, "
            f"but this dataset is defined at generator.dt = {dt:g} s"
        )


def record_of(table: Table, rec: dict[str, Any], where: str) -> tuple[np.ndarray, np.ndarray, int]:
    """``(y [n], u [n], start)`` of one configured stretch; every sample of it must be a number."""
    y_all = _column(table, rec["output"], "output")
    u_all = _column(table, rec["input"], "input")
    n_rows = len(y_all)
    start = int(rec.get("start") or 0)
    stop = n_rows if rec.get("stop") is None else int(rec["stop"])
    if not start < stop <= n_rows:
        raise DataError(f"{where}: the stretch [{start}, {stop}) is outside {table.source} ({n_rows} data rows)")
    for name, col in ((rec["output"], y_all), (rec["input"], u_all)):
        bad = np.flatnonzero(~np.isfinite(col[start:stop]))
        if bad.size:
            row = start + int(bad[0])
            raise DataError(f"{table.where(row)}: column {name!r} is empty or not a number inside {where}")
    return y_all[start:stop], u_all[start:stop], start


def window_starts(n: int, length: int, stride: int, cover_end: bool) -> np.ndarray:
    """Window starts on the grid ``0, stride, …``; plus ``n - length`` if asked and the grid stops short."""
    if n < length:
        return np.zeros(0, dtype=np.int64)
    starts = list(range(0, n - length + 1, stride))
    if cover_end and starts[-1] != n - length:
        starts.append(n - length)
    return np.asarray(starts, dtype=np.int64)


@register_builder("sysid-benchmark")
class SysidBenchmarkBuilder:
    """Windows of an estimation/test recording, split by the benchmark's own sample ranges."""

    def plan(self, cfg: dict[str, Any], ctx: BuildContext) -> list[ShardSpec]:
        _generator(cfg)
        records = _records(cfg)
        order = [s for s in SPLITS if s in records]
        for s in order:
            _upstream(cfg, records[s]["file"])
        return [ShardSpec(split=s, index=0, seed=0, payload={"record": s}) for s in order]

    def build_shard(self, cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
        gen = _generator(cfg)
        rec = _records(cfg)[spec.payload["record"]]
        where = f"config splits.{spec.payload['record']}"
        entry = _upstream(cfg, rec["file"])
        path = ctx.fetch(entry["url"], entry["sha256"])
        try:
            table = read_csv(path, rec["file"])
        except RefusedFile as exc:  # one record is the whole split: a bad file is an error here
            raise DataError(str(exc)) from None
        if gen.get("dt_column"):
            check_dt_column(table, gen["dt_column"], float(gen["dt"]))
        y, u, offset = record_of(table, rec, where)
        length = int((cfg.get("schema") or {}).get("L", 64))
        starts = window_starts(len(y), length, int(gen.get("stride", 32)), bool(rec.get("cover_end")))
        if ctx.progress is not None:
            ctx.progress(1)
        idx = starts[:, None] + np.arange(length)[None, :]
        x = y[idx][..., None].astype(np.float32)
        uu = u[idx][..., None].astype(np.float32)
        base = {"kind": "recording", **(gen.get("params") or {}), "source_file": rec["file"]}
        params = [json.dumps(base, sort_keys=True)] * len(starts)
        return ShardData(
            x=x, u=uu, dt=np.full(len(starts), float(gen["dt"]), dtype=np.float32), params=params,
            columns={"source_file": [rec["file"]] * len(starts), "start_index": starts + offset},
            counts={"records": 1, "windows": len(starts)},
        )
