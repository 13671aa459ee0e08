"""Processing one recorded run: breaks, unwrapping, velocity estimation, resampling, windows.

Steps 2–7 of `dynfm.data.builders.recordings`: `Processing` is the processing of a dataset, parsed
from its ``generator`` section (errors name the field); `process_table` turns one `Table` into the
run's windows and counters (`RunWindows`), or refuses the run (`RefusedFile`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dynfm.data.builders.recordings_read import RefusedFile, Table
from dynfm.data.trajectory import DataError

log = logging.getLogger("dynfm.data.recordings")

COUNT_KEYS = (
    "files",
    "files_used",
    "refused_files",
    "refused_missing_column",
    "refused_nonmonotonic_time",
    "refused_unparseable",
    "refused_too_short",
    "rows_with_nan",
    "time_gaps",
    "windows",
    "windows_refused_gap",
    "windows_refused_nan",
)



# ----------------------------------------------------------------------------- processing
@dataclass
class Processing:
    """The processing of one recorded dataset, parsed from ``generator`` (errors name the field)."""

    time: str
    states: list[str]
    actions: list[str]
    length: int
    stride: int
    derive: dict[str, dict[str, Any]] = field(default_factory=dict)
    unwrap: list[str] = field(default_factory=list)
    skip_rows: int = 0
    factor: int = 1
    cutoff_hz: float | None = None
    order: int = 4
    gap_tolerance: float = 0.5
    on_bad_file: str = "refuse"
    fmt: str = "auto"
    params: dict[str, Any] = field(default_factory=dict)
    state_names: list[str] = field(default_factory=list)

    @property
    def source_columns(self) -> list[str]:
        """Columns a run must have."""
        cols = [self.time] + [s for s in self.states if s not in self.derive] + list(self.actions)
        cols += [d["from"] for d in self.derive.values()]
        return list(dict.fromkeys(cols))

    @classmethod
    def from_config(cls, cfg: dict[str, Any]) -> Processing:
        gen = cfg.get("generator")
        if not isinstance(gen, dict):
            raise DataError(f"config {cfg.get('id', '?')}: missing 'generator' section")
        known = {
            "time", "states", "actions", "derive", "unwrap", "skip_rows", "resample", "stride", "gap_tolerance",
            "on_bad_file", "format", "params", "root", "files", "filter",
        }
        unknown = set(gen) - known
        if unknown:
            raise DataError(f"config generator: unknown field(s) {sorted(unknown)}; known: {sorted(known)}")
        schema = cfg.get("schema") or {}
        length = schema.get("L", 64)
        if not isinstance(length, int) or length < 2:
            raise DataError(f"config schema.L: must be an integer >= 2, got {length!r}")

        def _names(key: str, required: bool) -> list[str]:
            v = gen.get(key, [] if not required else None)
            if v is None or not isinstance(v, list) or not all(isinstance(s, str) and s for s in v):
                raise DataError(f"config generator.{key}: must be a list of column names, got {v!r}")
            return list(v)

        time_col = gen.get("time")
        if not isinstance(time_col, str) or not time_col:
            raise DataError(f"config generator.time: the time column name is required, got {time_col!r}")
        states = _names("states", True)
        if not states:
            raise DataError("config generator.states: at least one state column is required")
        actions = _names("actions", False)
        unwrap = _names("unwrap", False)
        derive_in = gen.get("derive", {}) or {}
        if not isinstance(derive_in, dict):
            raise DataError("config generator.derive: a mapping {velocity_name: {from: column}}")
        filt = gen.get("filter", {}) or {}
        resample = gen.get("resample", {}) or {}
        if not isinstance(filt, dict) or not isinstance(resample, dict):
            raise DataError("config generator.filter / generator.resample: must be mappings")
        factor = resample.get("factor", 1)
        if not isinstance(factor, int) or factor < 1:
            raise DataError(f"config generator.resample.factor: an integer >= 1, got {factor!r}")
        cutoff = filt.get("cutoff_hz")
        if cutoff is not None and (not isinstance(cutoff, (int, float)) or cutoff <= 0):
            raise DataError(f"config generator.filter.cutoff_hz: a positive number, got {cutoff!r}")
        order = filt.get("order", 4)
        if not isinstance(order, int) or not 1 <= order <= 8:
            raise DataError(f"config generator.filter.order: an integer in 1..8, got {order!r}")
        if (factor > 1 or derive_in) and cutoff is None:
            raise DataError("config generator.filter.cutoff_hz: required for resampling and derived velocities")
        derive: dict[str, dict[str, Any]] = {}
        for name, spec in derive_in.items():
            src = spec.get("from") if isinstance(spec, dict) else spec
            if not isinstance(src, str):
                raise DataError(f"config generator.derive.{name}: needs 'from: <column>'")
            if name not in states:
                raise DataError(f"config generator.derive.{name}: not one of generator.states {states}")
            wrap = spec.get("unwrap", False) if isinstance(spec, dict) else False
            if not isinstance(wrap, bool):
                raise DataError(f"config generator.derive.{name}.unwrap: true or false, got {wrap!r}")
            derive[name] = {"from": src, "unwrap": wrap}
        for u in unwrap:
            if u not in states or u in derive:
                raise DataError(f"config generator.unwrap: {u!r} must be a (non-derived) state column")
        skip = gen.get("skip_rows", 0)
        if not isinstance(skip, int) or skip < 0:
            raise DataError(f"config generator.skip_rows: a non-negative integer, got {skip!r}")
        stride = gen.get("stride", length // 2)
        if not isinstance(stride, int) or stride < 1:
            raise DataError(f"config generator.stride: a positive integer, got {stride!r}")
        tol = gen.get("gap_tolerance", 0.5)
        if not isinstance(tol, (int, float)) or not 0 < tol < 1:
            raise DataError(f"config generator.gap_tolerance: a number in (0, 1), got {tol!r}")
        mode = gen.get("on_bad_file", "refuse")
        if mode not in ("refuse", "error"):
            raise DataError(f"config generator.on_bad_file: 'refuse' or 'error', got {mode!r}")
        fmt = gen.get("format", "auto")
        if fmt not in ("auto", "csv", "parquet"):
            raise DataError(f"config generator.format: 'auto', 'csv' or 'parquet', got {fmt!r}")
        params = gen.get("params", {}) or {}
        if not isinstance(params, dict):
            raise DataError("config generator.params: a mapping (stored in every window's params)")
        d_x = schema.get("d_x", len(states))
        d_u = schema.get("d_u", max(1, len(actions)))
        if d_x != len(states):
            raise DataError(f"config schema.d_x = {d_x} but generator.states has {len(states)} columns")
        if d_u != max(1, len(actions)):
            raise DataError(f"config schema.d_u = {d_u} but generator.actions has {len(actions)} columns")
        return cls(
            time=time_col, states=states, actions=actions, length=length, stride=stride, derive=derive,
            unwrap=unwrap, skip_rows=skip, factor=factor, cutoff_hz=None if cutoff is None else float(cutoff),
            order=order, gap_tolerance=float(tol), on_bad_file=mode, fmt=fmt, params=dict(params),
            state_names=list(schema.get("state_names") or states),
        )


@dataclass
class RunWindows:
    """What one run gave: windows plus counters."""

    x: np.ndarray
    u: np.ndarray
    dt: np.ndarray
    start: np.ndarray
    counts: dict[str, int]


def empty_counts() -> dict[str, int]:
    """Every counter of `COUNT_KEYS` at 0."""
    return dict.fromkeys(COUNT_KEYS, 0)


def _lowpass(sig: np.ndarray, fs: float, cutoff: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (no lag: states stay aligned with actions)."""
    from scipy.signal import butter, sosfiltfilt  # scipy.signal: slow import, kept off CLI start-up

    wn = min(cutoff / (0.5 * fs), 0.99)
    sos = butter(order, wn, output="sos")
    pad = min(3 * (2 * len(sos) + 1), sig.shape[0] - 1)
    return sosfiltfilt(sos, sig, axis=0, padlen=pad)


def process_table(tab: Table, proc: Processing) -> RunWindows:
    """Windows of one run (see the module docstring); raises `RefusedFile` for an unusable run."""
    counts = empty_counts()
    missing = [c for c in proc.source_columns if c not in tab.columns]
    if missing:
        raise RefusedFile(
            f"{tab.source}: missing column(s) {missing}; the file has {sorted(tab.columns)}", "refused_missing_column"
        )
    s0 = proc.skip_rows
    t = tab.columns[proc.time][s0:]
    lines = tab.lines[s0:]
    n = t.shape[0]
    need = (proc.length - 1) * proc.factor + proc.factor
    if n < need:
        raise RefusedFile(f"{tab.source}: {n} rows after skipping {s0}; a window needs {need}", "refused_too_short")
    used = proc.source_columns
    raw = np.stack([tab.columns[c][s0:] for c in used], axis=1)
    nan_row = ~np.all(np.isfinite(raw), axis=1)
    counts["rows_with_nan"] = int(nan_row.sum())
    if counts["rows_with_nan"]:
        first = int(np.flatnonzero(nan_row)[0])
        log.warning(
            "%s: %d row(s) with NaN or inf (first at %s %d); windows containing them are refused",
            tab.source, counts["rows_with_nan"], tab.unit, lines[first],
        )
    # Time must increase strictly between finite samples.
    fin = np.flatnonzero(np.isfinite(t))
    steps_fin = np.diff(t[fin])
    bad = np.flatnonzero(steps_fin <= 0)
    if bad.size:
        r = fin[bad[0] + 1]
        raise RefusedFile(
            f"{tab.source} {tab.unit} {lines[r]}: time {t[r]!r} does not increase (previous {t[fin[bad[0]]]!r})",
            "refused_nonmonotonic_time",
        )
    steps = np.diff(t)
    ok_steps = steps[np.isfinite(steps)]
    if ok_steps.size == 0:
        raise RefusedFile(f"{tab.source}: no finite time steps", "refused_unparseable")
    h = float(np.median(ok_steps))
    irregular = np.isfinite(steps) & (np.abs(steps / h - 1.0) > proc.gap_tolerance)
    counts["time_gaps"] = int(irregular.sum())
    # brk[i]: the step from row i to row i+1 is unusable (gap, or NaN on either side).
    brk = irregular | ~np.isfinite(steps) | nan_row[:-1] | nan_row[1:]
    # Per-segment signal processing (filters never run across a break).
    col = {c: raw[:, k] for k, c in enumerate(used)}
    states = np.full((n, len(proc.states)), np.nan)
    actions = np.zeros((n, max(1, len(proc.actions))))
    fs = 1.0 / h
    cuts = np.flatnonzero(brk) + 1
    bounds = np.concatenate([[0], cuts, [n]])
    unwrap_cols = set(proc.unwrap) | {d["from"] for d in proc.derive.values() if d["unwrap"]}
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b - a < 2 or nan_row[a]:
            continue
        seg = {c: (np.unwrap(col[c][a:b]) if c in unwrap_cols else col[c][a:b]) for c in used}
        filt = proc.factor > 1
        for k, name in enumerate(proc.states):
            if name in proc.derive:
                src = seg[proc.derive[name]["from"]]
                states[a:b, k] = np.gradient(_lowpass(src, fs, proc.cutoff_hz, proc.order), t[a:b])
            else:
                v = seg[name]
                states[a:b, k] = _lowpass(v, fs, proc.cutoff_hz, proc.order) if filt else v
        for k, name in enumerate(proc.actions):
            actions[a:b, k] = seg[name]
    q = proc.factor
    # Kept samples: rows 0, q, 2q, ... ; an action is the mean of its q raw samples.
    n_keep = n // q
    keep = np.arange(n_keep) * q
    if q > 1:
        act_keep = actions[: n_keep * q].reshape(n_keep, q, -1).mean(axis=1)
    else:
        act_keep = actions
    # A window [s, s+L) of kept samples covers raw rows keep[s] .. keep[s+L-1] + q - 1.
    brk_c = np.concatenate([[0], np.cumsum(brk)])
    nan_c = np.concatenate([[0], np.cumsum(nan_row)])
    span = (proc.length - 1) * q + q  # raw rows covered
    starts = np.arange(0, n_keep - proc.length + 1, proc.stride)
    r0 = keep[starts]
    r1 = r0 + span - 1  # last raw row covered
    has_brk = (brk_c[r1] - brk_c[r0]) > 0
    has_nan = (nan_c[r1 + 1] - nan_c[r0]) > 0
    counts["windows_refused_nan"] = int(has_nan.sum())
    counts["windows_refused_gap"] = int((has_brk & ~has_nan).sum())
    good = starts[~(has_brk | has_nan)]
    idx = keep[good][:, None] + (np.arange(proc.length) * q)[None, :]
    x = states[idx]  # [W, L, d_x]
    u = act_keep[good[:, None] + np.arange(proc.length)[None, :]]
    for name in proc.unwrap:
        k = proc.states.index(name)
        shift = np.floor((x[:, 0, k] + np.pi) / (2 * np.pi)) * 2 * np.pi
        x[:, :, k] -= shift[:, None]
    tw = t[idx]
    dt = (tw[:, -1] - tw[:, 0]) / (proc.length - 1)  # mean step of the kept samples
    counts["windows"] = int(len(good))
    if not np.all(np.isfinite(x)) or not np.all(np.isfinite(u)):  # pragma: no cover - guarded by the break logic
        raise DataError(f"{tab.source}: internal error, a window holds NaN after the break checks")
    return RunWindows(
        x=x.astype(np.float32), u=u.astype(np.float32), dt=dt.astype(np.float32),
        start=(good * q + s0).astype(np.int64), counts=counts,
    )
