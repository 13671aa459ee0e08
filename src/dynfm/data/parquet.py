"""The canonical Parquet layout of a trajectory file (docs/design.md, "Trajectory data").

One row per trajectory. ``x`` and ``u`` are *flat* fixed-size lists of float32 (``L·d_x`` and
``L·d_u`` values, row-major over time), which Arrow stores as one contiguous float buffer: a
whole column becomes a numpy array with a reshape and no per-row Python work. Nested
``list<list<float>>`` columns would load about 100× slower. Floats use zstd with
byte_stream_split; the shapes go in the schema metadata so a reader can check them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dynfm.data.trajectory import DataError
from dynfm.fileio import atomic_path

SCHEMA_KEY = b"dynfm"
FLOAT_LIST_COLUMNS = ("f_support", "f_alpha")


def _fixed_list(arr: np.ndarray) -> pa.FixedSizeListArray:
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    n = arr.shape[0]
    width = int(np.prod(arr.shape[1:])) if arr.ndim > 1 else 1
    flat = pa.array(arr.reshape(-1), type=pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, width) if n else pa.array([], pa.list_(pa.float32(), width))


def _var_list(rows: Any) -> pa.ListArray:
    """A list<float32> column from a list of 1-d arrays (or a 2-d array, one row each)."""
    rows = [np.asarray(r, dtype=np.float32).reshape(-1) for r in rows]
    offsets = np.zeros(len(rows) + 1, dtype=np.int32)
    np.cumsum([r.size for r in rows], out=offsets[1:])
    values = np.concatenate(rows) if rows else np.zeros(0, np.float32)
    return pa.ListArray.from_arrays(pa.array(offsets), pa.array(values, type=pa.float32()))


def build_table(
    traj_id: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    dt: np.ndarray,
    params: list[str],
    columns: dict[str, Any] | None = None,
    meta: dict[str, Any] | None = None,
) -> pa.Table:
    """Assemble an Arrow table in the canonical layout; ``meta`` goes into the schema metadata."""
    n, L, d_x = x.shape
    d_u = u.shape[2]
    cols: dict[str, pa.Array] = {
        "traj_id": pa.array(np.asarray(traj_id, dtype=np.int64)),
        "x": _fixed_list(x),
        "u": _fixed_list(u),
        "dt": pa.array(np.asarray(dt, dtype=np.float32)),
        "params": pa.array(list(params), type=pa.string()),
    }
    for name, values in (columns or {}).items():
        if name in FLOAT_LIST_COLUMNS:
            cols[name] = _var_list(values)
        elif isinstance(values, np.ndarray) and values.ndim == 1:
            cols[name] = pa.array(values)
        else:
            cols[name] = pa.array(list(values))
    shape_meta = {"L": L, "d_x": d_x, "d_u": d_u, "rows": n, **(meta or {})}
    schema_meta = {SCHEMA_KEY: json.dumps(shape_meta, sort_keys=True).encode()}
    return pa.table(cols).replace_schema_metadata(schema_meta)


def write_table(path: Path, table: pa.Table, row_group_size: int = 8192) -> None:
    """Write atomically (`dynfm.fileio.atomic_path`: a temp file beside it, fsynced, renamed into place)."""
    float_cols = []  # byte_stream_split takes Parquet leaf paths: "x.list.element" for a list column
    for f in table.schema:
        if pa.types.is_floating(f.type):
            float_cols.append(f.name)
        elif (pa.types.is_list(f.type) or pa.types.is_fixed_size_list(f.type)) and pa.types.is_floating(
            f.type.value_type
        ):
            float_cols.append(f"{f.name}.list.element")
    with atomic_path(path) as tmp:
        pq.write_table(
            table,
            tmp,
            compression="zstd",
            compression_level=3,
            use_byte_stream_split=float_cols,
            use_dictionary=["params", "source_file"] if "source_file" in table.column_names else ["params"],
            row_group_size=row_group_size,
            write_statistics=["traj_id"],
        )


def read_meta(path: Path) -> dict[str, Any]:
    """The dynfm schema metadata of a file, without reading its data."""
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataError(f"{path}: not a readable Parquet file ({exc})") from exc
    raw = (schema.metadata or {}).get(SCHEMA_KEY)
    if raw is None:
        raise DataError(f"{path}: schema metadata 'dynfm' missing (not a dynfm trajectory file)")
    return json.loads(raw)


def read_columns(path: Path, columns: list[str] | None = None) -> dict[str, Any]:
    """Read a trajectory file into numpy arrays: ``x [N,L,d_x]``, ``u [N,L,d_u]`` and the rest."""
    path = Path(path)
    meta = read_meta(path)
    try:
        table = pq.read_table(path, columns=columns, use_threads=True)
    except (pa.ArrowInvalid, OSError) as exc:
        raise DataError(f"{path}: corrupt or truncated Parquet file ({exc})") from exc
    L, d_x, d_u = int(meta["L"]), int(meta["d_x"]), int(meta["d_u"])
    out: dict[str, Any] = {"meta": meta}
    n = table.num_rows
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        if name in ("x", "u"):
            d = d_x if name == "x" else d_u
            if not pa.types.is_fixed_size_list(col.type) or col.type.list_size != L * d:
                raise DataError(f"{path}: column '{name}' must be fixed_size_list<float32, {L * d}>, got {col.type}")
            values = col.values.to_numpy(zero_copy_only=False)
            out[name] = values.reshape(n, L, d)
        elif name in FLOAT_LIST_COLUMNS:
            offsets = col.offsets.to_numpy()
            values = col.values.to_numpy(zero_copy_only=False)
            out[name] = [values[offsets[i] : offsets[i + 1]] for i in range(n)]
        elif name in ("params", "source_file"):
            out[name] = col.to_pylist()
        else:
            out[name] = col.to_numpy(zero_copy_only=False)
    return out
