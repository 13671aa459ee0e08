"""Reading recorded runs: a CSV or Parquet file → a `Table` of float64 columns (step 1 of `recordings`).

A file that cannot be used raises `RefusedFile`, whose ``reason`` is the build counter it goes to
(``refused_unparseable``, ``refused_missing_column``, …); every message names the file and line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dynfm.data.trajectory import DataError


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
    """A CSV run: leading ``#`` comment lines, one header line, then numeric rows.

    Header names may be double-quoted (MATLAB's ``writetable`` exports, e.g. the nonlinearbenchmark.org
    files ``"V1","V2",``); the quotes are not part of the name.
    """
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
    header = [h.strip().strip('"').strip() for h in raw_lines[i].split(",")]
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
