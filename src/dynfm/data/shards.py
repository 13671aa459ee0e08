"""One shard of a dataset build: run the builder, check its rows, write the part file.

The same function runs in every engine — serially, in a local process pool and as a Ray task
(`dynfm.data.ray_engine`) — so a shard's bytes do not depend on where it ran. The pipeline around
it (plan, resume, finalize) is `dynfm.data.build`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from dynfm.data import parquet
from dynfm.data.builders import BuildContext, ShardData, ShardSpec, get_builder
from dynfm.data.trajectory import DataError


def check_shard(data: ShardData, cfg: dict[str, Any], spec: ShardSpec) -> None:
    """No NaN or inf trajectory is ever written; shapes follow the schema."""
    s = cfg["schema"]
    L, d_x, d_u = s["L"], s["d_x"], s["d_u"]
    n = len(data)
    if data.x.shape != (n, L, d_x) or data.u.shape != (n, L, d_u):
        raise DataError(
            f"shard {spec.key}: builder returned x {data.x.shape}, u {data.u.shape}; "
            f"the schema wants [n, {L}, {d_x}] and [n, {L}, {d_u}]"
        )
    if not (np.all(np.isfinite(data.x)) and np.all(np.isfinite(data.u))):
        raise DataError(f"shard {spec.key}: builder returned NaN or inf values; refusing to write them")
    if len(data.params) != n or np.asarray(data.dt).shape != (n,):
        raise DataError(f"shard {spec.key}: params/dt must have one entry per row ({n})")


def run_shard(
    builder_name: str, cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext, part: Path
) -> dict[str, int]:
    """Build one shard and write its part file; returns the shard's counters."""
    builder = get_builder(builder_name)
    data = builder.build_shard(cfg, spec, ctx)
    check_shard(data, cfg, spec)
    table = parquet.build_table(
        np.arange(len(data), dtype=np.int64),
        data.x,
        data.u,
        data.dt,
        data.params,
        data.columns,
        meta={"counts": data.counts, "split": spec.split, "shard": spec.key},
    )
    parquet.write_table(part, table)
    return dict(data.counts)


def part_ok(path: Path) -> bool:
    """Whether a part file from an earlier (maybe killed) build is whole; an unreadable one is deleted."""
    if not path.exists():
        return False
    try:
        parquet.read_meta(path)
        pq.ParquetFile(path).metadata  # noqa: B018 - reads the footer
        return True
    except Exception:  # noqa: BLE001 - any unreadable part is rebuilt
        path.unlink(missing_ok=True)
        return False
