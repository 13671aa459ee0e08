"""HDF5 export for h5py users: ``/x [N, L, d_x]``, ``/u``, ``/traj_id``, ``/dt``, ``/params``.

Datasets are chunked along N (whole trajectories per chunk) with gzip + shuffle; the split
membership is ``/split`` (strings) and the manifest is a root attribute, so one file carries its
own provenance. Written to a temp name and renamed, like every other file of dynfm.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from dynfm.data.api import read_split
from dynfm.data.manifest import Manifest
from dynfm.data.trajectory import DataError
from dynfm.fileio import atomic_path


def export_hdf5(manifest: Manifest, out: Path, splits: list[str] | None = None, chunk_rows: int = 256) -> Path:
    """Write the given splits (default: all) of a built dataset to one HDF5 file."""
    splits = splits or list(manifest.data["splits"])
    parts = [read_split(manifest, s) for s in splits]
    x = np.concatenate([p["x"] for p in parts])
    u = np.concatenate([p["u"] for p in parts])
    names = [s for s, p in zip(splits, parts, strict=True) for _ in range(len(p["traj_id"]))]
    out = Path(out)
    str_t = h5py.string_dtype("utf-8")
    with atomic_path(out) as tmp:
        with h5py.File(tmp, "w") as h5:
            rows = max(1, min(chunk_rows, x.shape[0]))
            kw = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
            h5.create_dataset("x", data=x, chunks=(rows, *x.shape[1:]), **kw)
            h5.create_dataset("u", data=u, chunks=(rows, *u.shape[1:]), **kw)
            h5.create_dataset("traj_id", data=np.concatenate([p["traj_id"] for p in parts]), chunks=(rows,), **kw)
            h5.create_dataset("dt", data=np.concatenate([p["dt"] for p in parts]), chunks=(rows,), **kw)
            h5.create_dataset("params", data=[q for p in parts for q in p["params"]], dtype=str_t, chunks=(rows,), **kw)
            h5.create_dataset("split", data=names, dtype=str_t, chunks=(rows,), **kw)
            if "d_x" in parts[0]:
                h5.create_dataset("d_x", data=np.concatenate([p["d_x"] for p in parts]), chunks=(rows,), **kw)
            h5.attrs["manifest"] = json.dumps(manifest.data, sort_keys=True)
            h5.attrs["manifest_sha256"] = manifest.sha256
            h5.attrs["dataset"] = manifest.spec
    return out


def read_hdf5(path: Path) -> dict:
    """Read an export back (checks that it is one: the manifest attribute must be there)."""
    try:
        with h5py.File(path, "r") as h5:
            if "manifest" not in h5.attrs:
                raise DataError(f"{path}: root attribute 'manifest' missing (not a dynfm export)")
            return {
                "x": h5["x"][...],
                "u": h5["u"][...],
                "traj_id": h5["traj_id"][...],
                "dt": h5["dt"][...],
                "params": [p.decode() if isinstance(p, bytes) else p for p in h5["params"][...]],
                "split": [p.decode() if isinstance(p, bytes) else p for p in h5["split"][...]],
                "manifest": json.loads(h5.attrs["manifest"]),
            }
    except OSError as exc:
        raise DataError(f"{path}: corrupt or truncated HDF5 file ({exc})") from exc
