"""The build pipeline: config → shards → Parquet files → manifest.

What is the same for every dataset lives here, so builders stay small:

1. ``plan``: the builder lists every shard with its split and seed.
2. Shards run serially, over local processes (``workers``) or on Ray (``engine="ray"``). Each
   finished shard is written atomically to ``.parts/<split>-NNNNN.parquet``; a killed build
   resumes from the parts that exist (a part that cannot be read is rebuilt). Parts are tied to
   the config by its fingerprint, so a changed config never mixes with old parts.
3. ``finalize``: trajectory ids are assigned in plan order, the parts become
   ``data/<split>-NNNNN-of-MMMMM.parquet``, and the manifest gets the splits, the fraction
   subsets of the protocol, the training-pool statistics and the sha256 of every file.

Because every shard depends only on (config, seed) and ids only on plan order, a resumed build
ends with the same bytes — and the same manifest — as an uninterrupted one.

**The cache key.** A built folder is reused only while its ``build.key`` matches
`dynfm.data.build_key.build_key` (the config, the versions and the code; see that module).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from dynfm.data import cache, parquet
from dynfm.data.build_key import BUILD_KEY, build_key, key_digest, read_key, stale_reason, write_key
from dynfm.data.builders import BuildContext, ShardSpec, get_builder
from dynfm.data.manifest import MANIFEST, Manifest, compact_ids, fraction_key
from dynfm.data.ray_engine import run_on_ray
from dynfm.data.registry import DatasetDef, resolve
from dynfm.data.shards import part_ok, run_shard
from dynfm.data.trajectory import DataError
from dynfm.fileio import sha256_file
from dynfm.version import __version__

PARTS = ".parts"
def fingerprint(cfg: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(cfg, sort_keys=True, default=str).encode()).hexdigest()[:16]


def published_manifest(d: DatasetDef, preset: str | None) -> Path:
    """``datasets/<id>/<version>/manifest.json``, or ``.../presets/<preset>/manifest.json`` for a preset."""
    return d.published_manifest_for(preset)


def cached_manifest(d: DatasetDef, preset: str | None, cfg: dict[str, Any] | None = None) -> Manifest | None:
    """The cached manifest of (d, preset) if it is current, else None (missing or stale).

    Current means: its ``build.key`` equals `build_key`, or the manifest equals the published one
    (then the key is refreshed, so the next look-up is cheap)."""
    out = cache.dataset_dir(d.id, d.version, preset)
    if not (out / MANIFEST).exists():
        return None
    cfg = cfg if cfg is not None else d.resolved_config(preset)
    key = build_key(cfg)
    old = read_key(out)
    if old is not None and key_digest(old) == key_digest(key):
        return Manifest.load(out / MANIFEST)
    pub = published_manifest(d, preset)
    if pub.exists():
        m = Manifest.load(out / MANIFEST)
        if m.sha256 == Manifest.load(pub).sha256:
            write_key(out, key)
            return m
    return None


def validate_common(cfg: dict[str, Any], where: str) -> None:
    """Fields every config shares; builders validate their own ``generator`` section."""
    schema = cfg.get("schema") or {}
    for key in ("L", "d_x", "d_u"):
        v = schema.get(key)
        if not isinstance(v, int) or v < 1:
            raise DataError(f"{where}: schema.{key} must be a positive integer, got {v!r}")
    proto = cfg.get("protocol") or {}
    for f in proto.get("fractions", []):
        if not (isinstance(f, (int, float)) and 0 < f <= 1):
            raise DataError(f"{where}: protocol.fractions entries must be in (0, 1], got {f!r}")
    reps = proto.get("repeats", 0)
    if not isinstance(reps, int) or reps < 0:
        raise DataError(f"{where}: protocol.repeats must be a non-negative integer, got {reps!r}")


def _progress(total: int, desc: str, enabled: bool):
    return tqdm(total=total, desc=desc, unit="shard", disable=not enabled, file=sys.stderr, leave=False)


def _run_all(
    todo: list[ShardSpec],
    builder: str,
    cfg: dict,
    ctx: BuildContext,
    parts: Path,
    workers: int,
    engine: str,
    show: bool,
) -> None:
    bar = _progress(len(todo), f"build {cfg['id']}", show)
    try:
        if engine == "ray":
            for _ in run_on_ray(todo, builder, cfg, ctx, parts):
                bar.update(1)
        elif workers > 1 and len(todo) > 1:
            with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
                futs = [pool.submit(run_shard, builder, cfg, s, ctx, parts / f"{s.key}.parquet") for s in todo]
                for fut in as_completed(futs):
                    fut.result()
                    bar.update(1)
        elif engine == "local":
            for s in todo:
                run_shard(builder, cfg, s, ctx, parts / f"{s.key}.parquet")
                bar.update(1)
        else:
            raise ValueError(f"unknown engine {engine!r}: use 'local' or 'ray'")
    finally:
        bar.close()


def fraction_subsets(train_ids: list[int], fractions: Iterable[float], repeats: int, seed: int) -> dict[str, Any]:
    """Training subsets of the data-fraction protocol.

    Each (fraction, repeat) is drawn independently from its own seed ``(seed, fraction, repeat)``
    — subsets of different fractions are not nested — so adding a fraction or a repeat never
    changes an existing subset. Fraction 1.0 is the whole pool for every repeat: stored as the
    string ``"train"`` instead of 20 copies of the same ids.
    """
    ids = np.asarray(train_ids, dtype=np.int64)
    out: dict[str, Any] = {}
    for f in fractions:
        if float(f) >= 1.0:
            out[fraction_key(1.0)] = "train"
            continue
        k = max(1, int(round(float(f) * len(ids))))
        subs = []
        for r in range(repeats):
            rng = np.random.default_rng([int(seed), int(round(float(f) * 1_000_000)), r])
            subs.append(np.sort(rng.choice(ids, size=k, replace=False)).tolist())
        out[fraction_key(f)] = subs
    return out


class _Stats:
    """Streaming per-dimension mean/std in float64 (the pool may not fit in memory)."""

    def __init__(self) -> None:
        self.n = 0
        self.sx = self.sxx = self.su = self.suu = None

    def add(self, x: np.ndarray, u: np.ndarray) -> None:
        xs = x.reshape(-1, x.shape[-1]).astype(np.float64)
        us = u.reshape(-1, u.shape[-1]).astype(np.float64)
        if self.sx is None:
            self.sx, self.sxx = np.zeros(xs.shape[1]), np.zeros(xs.shape[1])
            self.su, self.suu = np.zeros(us.shape[1]), np.zeros(us.shape[1])
        self.n += xs.shape[0]
        self.sx += xs.sum(0)
        self.sxx += (xs**2).sum(0)
        self.su += us.sum(0)
        self.suu += (us**2).sum(0)

    def result(self) -> dict[str, list[float]]:
        if not self.n:
            return {}
        mx, mu = self.sx / self.n, self.su / self.n
        sdx = np.sqrt(np.maximum(self.sxx / self.n - mx**2, 0.0))
        sdu = np.sqrt(np.maximum(self.suu / self.n - mu**2, 0.0))
        r = lambda a: [float(f"{v:.9g}") for v in a]  # noqa: E731 - stable text in the manifest
        return {"x_mean": r(mx), "x_std": r(sdx), "u_mean": r(mu), "u_std": r(sdu)}


def finalize(d: DatasetDef, cfg: dict, plan: list[ShardSpec], out: Path, ctx: BuildContext) -> Manifest:
    parts = out / PARTS
    data_dir = out / "data"
    (out / MANIFEST).unlink(missing_ok=True)  # from here on the old files are gone: no manifest may point at them
    if data_dir.exists():
        shutil.rmtree(data_dir)
    per_split: dict[str, list[ShardSpec]] = {}
    for s in plan:
        per_split.setdefault(s.split, []).append(s)
    next_id = 0
    files, splits, counts = [], {}, {}
    stats = _Stats()
    ids_of: dict[str, int] = {}
    rows_per_split: dict[str, int] = {}
    for s in plan:  # ids follow plan order
        n = int(parquet.read_meta(parts / f"{s.key}.parquet")["rows"])
        ids_of[s.key] = next_id
        next_id += n
        rows_per_split[s.split] = rows_per_split.get(s.split, 0) + n
    empty = sorted(k for k, v in rows_per_split.items() if v == 0)
    if empty:
        raise DataError(
            f"{d.folder / 'config.yaml'}: split(s) {empty} came out empty (every source refused or filtered?); "
            "see the warnings above — no manifest was written"
        )
    for split, specs in per_split.items():
        splits[split] = []
        for j, s in enumerate(specs):
            cols = parquet.read_columns(parts / f"{s.key}.parquet")
            meta = cols.pop("meta")
            n = int(meta["rows"])
            for k, v in (meta.get("counts") or {}).items():
                counts[k] = counts.get(k, 0) + int(v)
            ids = np.arange(ids_of[s.key], ids_of[s.key] + n, dtype=np.int64)
            extra = {k: v for k, v in cols.items() if k not in ("traj_id", "x", "u", "dt", "params")}
            rel = f"data/{split}-{j:05d}-of-{len(specs):05d}.parquet"
            table = parquet.build_table(
                ids,
                cols["x"],
                cols["u"],
                cols["dt"],
                cols["params"],
                extra,
                meta={"dataset": d.spec, "split": split},
            )
            parquet.write_table(out / rel, table)
            files.append(
                {
                    "path": rel,
                    "split": split,
                    "rows": n,
                    "bytes": (out / rel).stat().st_size,
                    "sha256": sha256_file(out / rel),
                }
            )
            splits[split].extend(ids.tolist())
            if split == "train":
                stats.add(cols["x"], cols["u"])
    proto = cfg.get("protocol") or {}
    fractions = (
        fraction_subsets(splits.get("train", []), proto.get("fractions", []), int(proto.get("repeats", 0)), cfg["seed"])
        if splits.get("train")
        else {}
    )
    schema = dict(cfg["schema"])
    manifest = Manifest(
        data={
            "dataset_id": d.id,
            "version": d.version,
            "preset": cfg.get("preset"),
            "dynfm_version": __version__,
            "generator": {
                "builder": cfg["builder"],
                "seed": cfg["seed"],
                "code_version": __version__,
                "config": {k: v for k, v in cfg.items() if k not in ("preset", "upstream")},
            },
            "schema": schema,
            "files": files,
            "splits": {k: compact_ids(v) for k, v in splits.items()},
            "fractions": fractions,
            "stats": stats.result(),
            "upstream": cfg.get("upstream", []),
            "summary": {"rows": {k: len(v) for k, v in splits.items()}, "counts": counts},
        }
    )
    card = d.folder / "README.md"
    if card.exists():  # the built folder is then a Hugging Face dataset of its own
        shutil.copyfile(card, out / "README.md")
    manifest.save(out / MANIFEST)
    shutil.rmtree(parts, ignore_errors=True)
    return manifest


def build_dataset(
    spec: str,
    *,
    preset: str | None = None,
    workers: int = 1,
    engine: str = "local",
    mirror: str | Path | None = None,
    force: bool = False,
    progress: bool = True,
    offline: bool = False,
) -> Manifest:
    """Build (or resume building) a dataset into the cache; returns its manifest."""
    d = resolve(spec)
    cfg = d.resolved_config(preset)
    where = str(d.folder / "config.yaml")
    validate_common(cfg, where)
    out = cache.dataset_dir(d.id, d.version, preset)
    if not force:
        current = cached_manifest(d, preset, cfg)
        # A build is reused only if its files still hash to its manifest: a damaged file (a bad
        # disk, an edited Parquet file) is rebuilt here, which is what `DataError` tells a reader to run.
        damaged = current.verify() if current is not None else []
        if current is not None and not damaged:
            return current
        if damaged:
            print(
                f"dynfm: rebuilding {d.spec}{'+' + preset if preset else ''} in {out}: {len(damaged)} problem(s) "
                f"with the cached files, e.g. {damaged[0]}",
                file=sys.stderr,
            )
        elif (out / MANIFEST).exists():
            print(
                f"dynfm: rebuilding {d.spec}{'+' + preset if preset else ''} in {out}: the cached build is stale "
                f"({stale_reason(read_key(out), build_key(cfg))})",
                file=sys.stderr,
            )
    key = build_key(cfg)
    ctx = BuildContext(cache_dir=cache.home(), mirror=cache.mirror(mirror), offline=offline)
    builder = get_builder(cfg["builder"])
    plan = builder.plan(cfg, ctx)
    if not plan:
        raise DataError(f"{where}: the builder planned no shards")
    keys = [s.key for s in plan]
    if len(set(keys)) != len(keys):
        raise DataError(f"{where}: the builder planned duplicate shards")
    parts = out / PARTS
    parts.mkdir(parents=True, exist_ok=True)
    (out / BUILD_KEY).unlink(missing_ok=True)  # written again only once the new manifest is saved
    fp_file = parts / "config.fingerprint"
    fp = key_digest(key)  # parts of another config or another code never mix with these
    if fp_file.exists() and fp_file.read_text().strip() != fp:
        shutil.rmtree(parts)
        parts.mkdir(parents=True)
    fp_file.write_text(fp)
    todo = [s for s in plan if not part_ok(parts / f"{s.key}.parquet")]
    _run_all(todo, cfg["builder"], cfg, ctx, parts, workers, engine, progress)
    manifest = finalize(d, cfg, plan, out, ctx)
    write_key(out, key)
    pub = published_manifest(d, preset)
    if pub.exists():
        published = Manifest.load(pub)
        if published.sha256 != manifest.sha256:
            label = d.spec + (f" (preset {preset})" if preset else "")
            print(
                f"warning: {label} built here (manifest sha256 {manifest.sha256}) differs from the published "
                f"{pub} (sha256 {published.sha256}); results on it will not validate",
                file=sys.stderr,
            )
    return manifest
