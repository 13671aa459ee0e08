"""Builder ``recordings``: real logs (CSV or Parquet runs) → windows of L steps, split by run.

Every recorded dataset (the three public rigs and a user's own, via ``dynfm datasets import``)
goes through the same processing, so that "how a window was cut" has one answer:

1. **Read** a run (CSV with optional leading ``#`` comment lines and a header, or Parquet).
   A missing column, a non-monotonic time column or an unparseable line *refuses the file*
   (``on_bad_file: refuse``, the default: a warning names the file and line, the run gives no
   windows, and ``refused_*`` counters record it) or aborts the build (``on_bad_file: error``).
2. **Skip** the first ``skip_rows`` rows (start-up transients).
3. **Breaks**: a row with a NaN in a used column, and a time step outside
   ``[1 - gap_tolerance, 1 + gap_tolerance] ×`` the run's median step, break the run. Filters and
   differences run per unbroken segment, and a window that would contain a break is refused
   (``windows_refused_gap``, ``windows_refused_nan``): a window always has regular steps.
4. **Unwrap** the angle columns named in ``unwrap`` per segment; each window is then shifted by
   a multiple of 2π so that it starts in [-π, π): angles are continuous inside a window.
5. **Velocities** named in ``derive`` are estimated by a *filtered difference*: a zero-phase
   Butterworth low-pass (``sosfiltfilt``, order ``order``, cut-off ``cutoff_hz``) of the angle,
   then a central difference (``numpy.gradient``). Zero-phase means no lag between a state and
   its velocity.
6. **Resample** (optional, an integer ``factor``): every state goes through the same zero-phase
   anti-alias low-pass, then every ``factor``-th sample is kept; each action is the mean over
   the ``factor`` raw samples of its interval (the average input applied between two kept
   samples, consistent with ``x[k+1] = f(x[k], u[k])``).
7. **Windows** of ``L`` rows with ``stride``, on a grid from the first kept row; ``dt`` of a
   window is the mean time step inside it; ``source_file`` and ``start_index`` (0-based data row
   of the window's first sample in the raw file) say exactly where it came from.

Splits are decided in ``plan`` from the run list, never per window, so no run straddles
splits: ``by: folder`` (upstream Train/Validate/Test folders), ``by: run`` (a seeded permutation
with ``val_runs`` / ``test_runs``) or ``by: file`` (explicit lists). Extra named splits such as
``fewshot-train`` / ``fewshot-test`` are planned as their own shards over the runs they name.

Files come from ``upstream`` (``url`` + ``sha256``, fetched via the mirror or a download) or, for
imports, from a local ``generator.root`` with ``files: [{path, sha256}]``, checked the same way.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dynfm.data.builders import SPLITS, BuildContext, ShardData, ShardSpec, register_builder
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


class RefusedFile(DataError):
    """A run that cannot be used; ``reason`` is the counter it goes to."""

    def __init__(self, message: str, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


# ----------------------------------------------------------------------------- reading
@dataclass
class Table:
    """One run as columns of float64, with the file line of every row (for error messages)."""

    source: str
    columns: dict[str, np.ndarray]
    lines: np.ndarray  # 1-based line (CSV) or row (Parquet) number of each row
    unit: str = "line"

    def where(self, row: int) -> str:
        return f"{self.source} {self.unit} {int(self.lines[row])}"


def read_csv(path: Path, name: str | None = None) -> Table:
    """A CSV run: leading ``#`` comment lines, one header line, then numeric rows."""
    name = name or str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise RefusedFile(f"{name}: not a UTF-8 text file ({exc})", "refused_unparseable") from exc
    raw_lines = text.splitlines()
    i = 0
    while i < len(raw_lines) and (not raw_lines[i].strip() or raw_lines[i].lstrip().startswith("#")):
        i += 1
    if i >= len(raw_lines):
        raise RefusedFile(f"{name}: no header line", "refused_unparseable")
    header = [h.strip() for h in raw_lines[i].split(",")]
    body = [(j + 1, s) for j, s in enumerate(raw_lines[i + 1 :], start=i + 1) if s.strip()]
    lines = np.array([j for j, _ in body], dtype=np.int64)
    rows = [s for _, s in body]
    try:
        data = np.loadtxt(rows, delimiter=",", dtype=np.float64, ndmin=2) if rows else np.zeros((0, len(header)))
        if data.shape[1] != len(header):
            raise ValueError("column count differs from the header")
    except ValueError:
        data = _parse_slow(rows, lines, header, name)
    return Table(source=name, columns={h: data[:, k] for k, h in enumerate(header)}, lines=lines)


def _parse_slow(rows: list[str], lines: np.ndarray, header: list[str], name: str) -> np.ndarray:
    """Row by row, to name the first bad line; empty cells become NaN (handled as breaks)."""
    out = np.empty((len(rows), len(header)), dtype=np.float64)
    for r, s in enumerate(rows):
        cells = s.split(",")
        if len(cells) != len(header):
            raise RefusedFile(
                f"{name} line {lines[r]}: {len(cells)} fields, the header has {len(header)}", "refused_unparseable"
            )
        for c, cell in enumerate(cells):
            cell = cell.strip()
            try:
                out[r, c] = float(cell) if cell else math.nan
            except ValueError:
                raise RefusedFile(
                    f"{name} line {lines[r]}: column {header[c]!r} value {cell!r} is not a number",
                    "refused_unparseable",
                ) from None
    return out


def read_parquet_run(path: Path, name: str | None = None) -> Table:
    """A Parquet run: one row per sample, numeric columns."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    name = name or str(path)
    try:
        tbl = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise RefusedFile(f"{name}: not a readable Parquet file ({exc})", "refused_unparseable") from exc
    cols = {}
    for c in tbl.column_names:
        try:
            cols[c] = tbl.column(c).to_numpy(zero_copy_only=False).astype(np.float64)
        except (pa.ArrowInvalid, TypeError, ValueError):
            continue  # non-numeric columns are not usable as states, actions or time
    return Table(source=name, columns=cols, lines=np.arange(1, tbl.num_rows + 1), unit="row")


def read_run(path: Path, name: str | None = None, fmt: str = "auto") -> Table:
    """A run in CSV or Parquet (``fmt`` auto: by suffix)."""
    if fmt == "auto":
        fmt = "parquet" if Path(path).suffix.lower() in (".parquet", ".pq") else "csv"
    return read_parquet_run(path, name) if fmt == "parquet" else read_csv(path, name)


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


def _empty_counts() -> dict[str, int]:
    return dict.fromkeys(COUNT_KEYS, 0)


def _lowpass(sig: np.ndarray, fs: float, cutoff: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (no lag: states stay aligned with actions)."""
    from scipy.signal import butter, sosfiltfilt

    wn = min(cutoff / (0.5 * fs), 0.99)
    sos = butter(order, wn, output="sos")
    pad = min(3 * (2 * len(sos) + 1), sig.shape[0] - 1)
    return sosfiltfilt(sos, sig, axis=0, padlen=pad)


def process_table(tab: Table, proc: Processing) -> RunWindows:
    """Windows of one run (see the module docstring); raises `RefusedFile` for an unusable run."""
    counts = _empty_counts()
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


# ----------------------------------------------------------------------------- files and splits
def file_entries(cfg: dict[str, Any]) -> list[dict[str, Any]]:
    """The runs of a dataset: ``upstream`` entries (url, sha256, path) or local ``generator.files``."""
    gen = cfg.get("generator") or {}
    if gen.get("files") is not None:
        root = gen.get("root")
        if not isinstance(root, str):
            raise DataError("config generator.root: the folder of the imported files is required with generator.files")
        entries = gen["files"]
        where = "generator.files"
    else:
        entries = cfg.get("upstream")
        where = "upstream"
    if not isinstance(entries, list) or not entries:
        raise DataError(f"config {where}: a non-empty list of {{path, sha256{', url' if where == 'upstream' else ''}}}")
    out = []
    seen = set()
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("path"), str) or not isinstance(e.get("sha256"), str):
            raise DataError(f"config {where}[{i}]: needs 'path' and 'sha256', got {e!r}")
        if where == "upstream" and not isinstance(e.get("url"), str):
            raise DataError(f"config upstream[{i}] ({e['path']}): needs 'url'")
        if e["path"] in seen:
            raise DataError(f"config {where}[{i}]: duplicate path {e['path']!r}")
        seen.add(e["path"])
        out.append(dict(e))
    return out


def _is_run(entry: dict[str, Any]) -> bool:
    return Path(entry["path"]).suffix.lower() in (".csv", ".parquet", ".pq")


def assign_splits(cfg: dict[str, Any], runs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Runs per split (train/val/test plus extra named splits), decided from the run list alone."""
    sp = cfg.get("splits") or {}
    by = sp.get("by", "run")
    paths = [r["path"] for r in runs]
    out: dict[str, list[dict[str, Any]]] = {}
    if by == "folder":
        folders = sp.get("folders") or {"train": "Train", "val": "Validate", "test": "Test"}
        for split, folder in folders.items():
            if split not in SPLITS:
                raise DataError(f"config splits.folders: unknown split {split!r}; known: {list(SPLITS)}")
            out[split] = [r for r in runs if Path(r["path"]).parts[0] == folder]
        used = sum(len(v) for v in out.values())
        if used != len(runs):
            stray = [p for p in paths if Path(p).parts[0] not in set(folders.values())][:3]
            raise DataError(f"config splits.folders: {len(runs) - used} run(s) in no split folder, e.g. {stray}")
    elif by == "run":
        n_val, n_test = sp.get("val_runs", 0), sp.get("test_runs", 0)
        for key, v in (("val_runs", n_val), ("test_runs", n_test)):
            if not isinstance(v, int) or v < 0:
                raise DataError(f"config splits.{key}: a non-negative integer, got {v!r}")
        if n_val + n_test >= len(runs):
            raise DataError(
                f"config splits: val_runs + test_runs = {n_val + n_test} leaves no training run of {len(runs)}"
            )
        order = np.random.default_rng([int(cfg.get("seed", 0)), 7]).permutation(len(runs))
        srt = sorted(range(len(runs)), key=lambda i: paths[i])  # independent of the listing order
        perm = [srt[i] for i in order]
        out["test"] = sorted((runs[i] for i in perm[:n_test]), key=lambda r: r["path"])
        out["val"] = sorted((runs[i] for i in perm[n_test : n_test + n_val]), key=lambda r: r["path"])
        out["train"] = sorted((runs[i] for i in perm[n_test + n_val :]), key=lambda r: r["path"])
    elif by == "file":
        by_path = {r["path"]: r for r in runs}
        for split in SPLITS:
            names = sp.get(split, [])
            if names == "all":
                names = paths
            unknown = [p for p in names if p not in by_path]
            if unknown:
                raise DataError(f"config splits.{split}: unknown run(s) {unknown[:3]}")
            if names:
                out[split] = [by_path[p] for p in names]
        seen: dict[str, str] = {}
        for split, rs in out.items():
            for r in rs:
                if r["path"] in seen:
                    raise DataError(f"config splits: run {r['path']!r} is in both {seen[r['path']]} and {split}")
                seen[r["path"]] = split
    else:
        raise DataError(f"config splits.by: 'folder', 'run' or 'file', got {by!r}")
    extra = sp.get("extra") or {}
    if not isinstance(extra, dict):
        raise DataError("config splits.extra: a mapping {split_name: [run paths]}")
    by_path = {r["path"]: r for r in runs}
    for name, names in extra.items():
        if name in SPLITS:
            raise DataError(f"config splits.extra: {name!r} is a standard split")
        unknown = [p for p in names if p not in by_path]
        if unknown:
            raise DataError(f"config splits.extra.{name}: unknown run(s) {unknown[:3]}")
        out[name] = [by_path[p] for p in names]
    return {k: v for k, v in out.items() if v}


def plan_recordings(cfg: dict[str, Any]) -> list[ShardSpec]:
    """Shards of ``runs_per_shard`` runs per split; the runs travel in the payload."""
    Processing.from_config(cfg)
    runs = [e for e in file_entries(cfg) if _is_run(e)]
    per = cfg.get("runs_per_shard", 100)
    if not isinstance(per, int) or per < 1:
        raise DataError(f"config runs_per_shard: a positive integer, got {per!r}")
    assigned = assign_splits(cfg, runs)
    cap = cfg.get("max_runs_per_split")  # presets: a small, fixed subset of runs per split
    if cap is not None:
        if not isinstance(cap, int) or cap < 1:
            raise DataError(f"config max_runs_per_split: a positive integer, got {cap!r}")
        assigned = {k: v[:cap] for k, v in assigned.items()}
    order = [s for s in SPLITS if s in assigned] + [s for s in assigned if s not in SPLITS]
    specs = []
    for split in order:
        rs = assigned[split]
        for index, a in enumerate(range(0, len(rs), per)):
            specs.append(ShardSpec(split=split, index=index, seed=0, payload={"files": rs[a : a + per]}))
    return specs


def _local_file(cfg: dict[str, Any], entry: dict[str, Any], ctx: BuildContext) -> Path:
    """The verified local copy of one run (upstream via ctx.fetch, import via its root)."""
    if "url" in entry:
        return ctx.fetch(entry["url"], entry["sha256"])
    from dynfm.data.download import ChecksumError
    from dynfm.fileio import sha256_file

    root = Path((cfg.get("generator") or {})["root"]).expanduser()
    path = (root / entry["path"]).resolve()
    if root.resolve() not in path.parents:
        raise DataError(f"config generator.files: {entry['path']!r} leaves the import folder {root}")
    if not path.is_file():
        raise DataError(f"{path}: file listed in the dataset definition is missing")
    actual = sha256_file(path)
    if actual != entry["sha256"].lower():
        raise ChecksumError(
            f"checksum mismatch for {path}: expected sha256 {entry['sha256']}, got {actual}; the file is not used "
            "(a changed recording is a new dataset version: re-run `dynfm datasets import`)"
        )
    return path


def build_recordings_shard(cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
    """Windows of every run in the shard, in run order; refused runs are counted, never half used."""
    proc = Processing.from_config(cfg)
    counts = _empty_counts()
    xs, us, dts, starts, sources = [], [], [], [], []
    for entry in spec.payload["files"]:
        counts["files"] += 1
        path = _local_file(cfg, entry, ctx)
        try:
            res = process_table(read_run(path, entry["path"], proc.fmt), proc)
        except RefusedFile as exc:
            if proc.on_bad_file == "error":
                raise
            log.warning("refused %s", exc)
            counts["refused_files"] += 1
            counts[exc.reason] += 1
            continue
        counts["files_used"] += 1
        for k, v in res.counts.items():
            counts[k] += v
        xs.append(res.x)
        us.append(res.u)
        dts.append(res.dt)
        starts.append(res.start)
        sources += [entry["path"]] * len(res.x)
        if ctx.progress is not None:
            ctx.progress(1)
    L, dx, du = proc.length, len(proc.states), max(1, len(proc.actions))
    x = np.concatenate(xs) if xs else np.zeros((0, L, dx), np.float32)
    u = np.concatenate(us) if us else np.zeros((0, L, du), np.float32)
    base = {"kind": "recording", **proc.params}
    params = [json.dumps({**base, "source_file": s}, sort_keys=True) for s in sources]
    if spec.split not in SPLITS:
        # An extra split re-uses runs of a standard split: count its windows under its own name,
        # so the build summary's totals are not doubled.
        counts = {f"{spec.split.replace('-', '_')}_windows": counts["windows"]}
    return ShardData(
        x=x, u=u, dt=np.concatenate(dts) if dts else np.zeros(0, np.float32), params=params,
        columns={"source_file": sources, "start_index": np.concatenate(starts) if starts else np.zeros(0, np.int64)},
        counts=counts,
    )


@register_builder("recordings")
class RecordingsBuilder:
    """Generic recordings: the column map and processing come from the config's generator section.

    A rig's builder subclasses this and overrides `resolve` to fill in its defaults and split rule.
    """

    def resolve(self, cfg: dict[str, Any]) -> dict[str, Any]:
        return cfg

    def plan(self, cfg: dict[str, Any], ctx: BuildContext) -> list[ShardSpec]:
        return plan_recordings(self.resolve(cfg))

    def build_shard(self, cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
        return build_recordings_shard(self.resolve(cfg), spec, ctx)
