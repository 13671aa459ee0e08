"""The Ray engine of dataset builds (``--engine ray``; Ray is the ``[distributed]`` extra).

Each shard is one Ray task running the same `dynfm.data.shards.run_shard` as the local engine, so a shard's bytes
do not depend on where it ran. ``RAY_ADDRESS`` (or an already initialized Ray) selects a
cluster; otherwise a local instance is started for the duration of the build. Part files are
written by the tasks themselves, so on a multi-node cluster the cache must be on a shared
filesystem.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from dynfm.data.builders import BuildContext, ShardSpec
from dynfm.data.shards import run_shard


def run_on_ray(
    todo: list[ShardSpec], builder: str, cfg: dict[str, Any], ctx: BuildContext, parts: Path
) -> Iterator[str]:
    """Run ``todo`` as Ray tasks, yielding each shard's key as its part file is written."""
    try:
        import ray  # optional dependency (the [distributed] extra), imported only for this engine
    except ImportError as exc:  # pragma: no cover - depends on the extra
        raise RuntimeError("--engine ray needs Ray: pip install 'dynfm[distributed]'") from exc

    started = False
    if not ray.is_initialized():
        ray.init(
            address=os.environ.get("RAY_ADDRESS"), include_dashboard=False, log_to_driver=False, configure_logging=False
        )
        started = True
    try:
        task = ray.remote(run_shard)
        pending = {task.remote(builder, cfg, s, ctx, parts / f"{s.key}.parquet"): s.key for s in todo}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                ray.get(ref)
                yield pending.pop(ref)
    finally:
        if started:
            ray.shutdown()
