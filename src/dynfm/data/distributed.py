"""Ray engine for dataset builds (the ``[distributed]`` extra).

Each shard is one Ray task running the same `run_shard` as the local engine, so a shard's bytes
do not depend on where it ran. ``RAY_ADDRESS`` (or an already initialized Ray) selects a
cluster; otherwise a local instance is started for the duration of the build. Part files are
written by the tasks themselves, so on a multi-node cluster the cache must be on a shared
filesystem.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from dynfm.data.builders import BuildContext, ShardSpec


def run_on_ray(
    todo: list[ShardSpec], builder: str, cfg: dict[str, Any], ctx: BuildContext, parts: Path
) -> Iterator[str]:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - depends on the extra
        raise RuntimeError("--engine ray needs Ray: pip install 'dynfm[distributed]'") from exc
    from dynfm.data.build import run_shard

    started = False
    if not ray.is_initialized():
        import os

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
