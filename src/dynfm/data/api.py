"""``dynfm.load_dataset``: from a dataset id to a verified in-memory `TrajectorySet`."""

from __future__ import annotations

import numpy as np

from dynfm.data import cache, parquet
from dynfm.data.build import build_dataset, cached_manifest
from dynfm.data.manifest import MANIFEST, Manifest
from dynfm.data.registry import card_header, resolve
from dynfm.data.trajectory import DataError, TrajectorySet, dynfm_split

_BASE_COLUMNS = ("traj_id", "x", "u", "dt", "params")


def open_manifest(
    spec: str, *, preset: str | None = None, build: bool = True, mirror: str | None = None, progress: bool = True
) -> Manifest:
    """The manifest of a built dataset; builds (or fetches and processes) it when missing or stale.

    A cached build made by other code (see `dynfm.data.build.cached_manifest`) is never served:
    results computed on it would name a manifest that nobody else can reproduce."""
    d = resolve(spec)
    out = cache.dataset_dir(d.id, d.version, preset)
    current = cached_manifest(d, preset)
    if current is not None:
        return current
    if not build:
        state = "is stale (built by other code)" if (out / MANIFEST).exists() else "is not built"
        flag = f" --preset {preset}" if preset else ""
        raise FileNotFoundError(f"{out / MANIFEST}: {d.spec}{flag} {state}; run `dynfm datasets build {d.spec}{flag}`")
    return build_dataset(d.spec, preset=preset, mirror=mirror, progress=progress)


def dataset_meta(spec: str, manifest: Manifest) -> dict:
    """Card metadata a model or the harness may look at (never test data)."""
    d = resolve(spec)
    cfg = d.resolved_config(manifest.data.get("preset"))
    return {
        "dataset": d.spec,
        "preset": manifest.data.get("preset"),
        "manifest_sha256": manifest.sha256,
        "title": cfg.get("title", ""),
        "source": cfg.get("source", "generated"),
        "has_simulator": bool(cfg.get("has_simulator", cfg.get("source", "generated") == "generated")),
        "schema": manifest.data["schema"],
        "card": card_header(d.folder / "README.md"),
    }


def read_split(manifest: Manifest, split: str, *, verify: bool = True) -> dict:
    """All columns of one split, concatenated in file order; each file is checksummed first."""
    entries = manifest.files_of(split)
    chunks = []
    for entry in entries:
        path = manifest.verify_file(entry) if verify else manifest.folder / entry["path"]
        chunks.append(parquet.read_columns(path))
    if not chunks:
        raise DataError(f"{manifest.path}: split {split!r} has no files")
    out: dict = {}
    for key in chunks[0]:
        if key == "meta":
            continue
        vals = [c[key] for c in chunks]
        out[key] = np.concatenate(vals) if isinstance(vals[0], np.ndarray) else [v for c in vals for v in c]
    return out


def load_dataset(
    spec: str,
    split: str = "train",
    *,
    fraction: float | None = None,
    repeat: int = 0,
    preset: str | None = None,
    build: bool = True,
    mirror: str | None = None,
    progress: bool = True,
) -> TrajectorySet:
    """Load one split of a dataset (``"name"`` or ``"name@v1"``) as a `TrajectorySet`.

    ``fraction`` and ``repeat`` select the training subset of the data-fraction protocol, by the
    explicit ids stored in the manifest. What is missing is built (or fetched and processed)
    first; every file is checked against its sha256 before it is read. ``split`` is dynfm's name
    (``train``, ``val``, ``test``) or the Hugging Face view's (``validation``: `dynfm_split`); the
    set's ``meta["split"]`` is dynfm's.
    """
    split = dynfm_split(split)
    manifest = open_manifest(spec, preset=preset, build=build, mirror=mirror, progress=progress)
    if fraction is not None and split != "train":
        raise ValueError(f"fraction subsets exist for the train split only, not {split!r}")
    cols = read_split(manifest, split)
    extra = {
        k: (v if isinstance(v, np.ndarray) else np.asarray(v, dtype=object))
        for k, v in cols.items()
        if k not in _BASE_COLUMNS
    }
    ts = TrajectorySet(
        x=cols["x"],
        u=cols["u"],
        dt=cols["dt"],
        ids=cols["traj_id"],
        params=cols["params"],
        stats=manifest.data["stats"],
        meta=dataset_meta(spec, manifest),
        extra=extra,
    )
    ts.meta["split"] = split
    if fraction is not None:
        ts = ts.select_ids(manifest.fraction_ids(fraction, repeat))
        ts.meta.update(fraction=float(fraction), repeat=int(repeat))
    return ts
