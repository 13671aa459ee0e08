"""`TrajectorySet`: the library's in-memory dataset.

A trajectory set is N windows of L steps: states ``x [N, L, d_x]`` and actions ``u [N, L, d_u]``
(float32), a sample time per trajectory, stable integer ids, the per-trajectory parameters (JSON
strings, so that the true vector field can be evaluated), the training-pool statistics used for
normalized metrics, and the dataset card's metadata. It is deliberately a thin wrapper over numpy
arrays: models and the harness index it, the data layer fills it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


class DataError(ValueError):
    """Raised for data that breaks the dataset contract; the message names the file and field."""


# dynfm's split names and the Hugging Face view's: the files are ``data/val-*.parquet`` (their bytes
# are published, so the name stays) and Hugging Face calls the split ``validation``. The one mapping,
# applied on both routes: the cards' ``configs:`` (`dynfm.data.importer.card_text`, checked against the
# committed cards by tests/test_data_format.py) and `TrajectorySet.to_hf`; `dynfm_split` takes either.
HF_SPLITS = {"train": "train", "val": "validation", "test": "test"}


def hf_data_files() -> list[dict[str, str]]:
    """A card's ``configs: [{config_name: default, data_files: ...}]`` entry: each Hugging Face split
    name (`HF_SPLITS`) with the files of dynfm's split (``data/<split>-*.parquet``)."""
    return [{"split": hf, "path": f"data/{ours}-*.parquet"} for ours, hf in HF_SPLITS.items()]


def dynfm_split(name: str) -> str:
    """dynfm's name of a split given either name (``validation`` → ``val``); others unchanged."""
    return {hf: ours for ours, hf in HF_SPLITS.items()}.get(name, name)


@dataclass
class TrajectorySet:
    """N trajectories of L steps with states, actions and their provenance."""

    x: np.ndarray
    u: np.ndarray
    dt: np.ndarray
    ids: np.ndarray
    params: list[str] = field(default_factory=list)
    stats: dict[str, list[float]] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.x = np.ascontiguousarray(self.x, dtype=np.float32)
        self.u = np.ascontiguousarray(self.u, dtype=np.float32)
        if self.x.ndim != 3:
            raise DataError(f"x must be [N, L, d_x], got shape {self.x.shape}")
        if self.u.ndim != 3 or self.u.shape[:2] != self.x.shape[:2]:
            raise DataError(f"u must be [N, L, d_u] with N, L of x {self.x.shape[:2]}, got {self.u.shape}")
        n = self.x.shape[0]
        dt = np.asarray(self.dt, dtype=np.float32)
        self.dt = np.full(n, float(dt), dtype=np.float32) if dt.ndim == 0 else dt.reshape(-1)
        if self.dt.shape[0] != n:
            raise DataError(f"dt must be a scalar or [N={n}], got shape {self.dt.shape}")
        self.ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        if self.ids.shape[0] != n:
            raise DataError(f"ids must be [N={n}], got shape {self.ids.shape}")
        if not self.params:
            self.params = ["{}"] * n
        if len(self.params) != n:
            raise DataError(f"params must have N={n} entries, got {len(self.params)}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        x: np.ndarray,
        u: np.ndarray | None = None,
        dt: float | np.ndarray = 1.0,
        *,
        ids: np.ndarray | None = None,
        params: Sequence[dict | str] | None = None,
        meta: dict[str, Any] | None = None,
    ) -> TrajectorySet:
        """Wrap a user's own arrays. ``u`` defaults to one zero action channel."""
        x = np.asarray(x, dtype=np.float32)
        if x.ndim == 2:
            x = x[None]
        if u is None:
            u = np.zeros((*x.shape[:2], 1), dtype=np.float32)
        u = np.asarray(u, dtype=np.float32)
        if u.ndim == 2 and x.shape[0] == 1 and u.shape[0] == x.shape[1]:
            u = u[None]
        if not np.all(np.isfinite(x)) or not np.all(np.isfinite(u)):
            raise DataError("from_arrays: x and u must be finite (found NaN or inf)")
        n = x.shape[0]
        ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
        plist = [p if isinstance(p, str) else json.dumps(p) for p in params] if params else []
        ts = cls(x=x, u=u, dt=dt, ids=ids, params=plist, meta=dict(meta or {}))
        ts.stats = compute_stats(ts.x, ts.u)
        return ts

    # ------------------------------------------------------------------ shape helpers
    def __len__(self) -> int:
        return int(self.x.shape[0])

    @property
    def L(self) -> int:  # noqa: N802 - the contract's name
        return int(self.x.shape[1])

    @property
    def d_x(self) -> int:
        return int(self.x.shape[2])

    @property
    def d_u(self) -> int:
        return int(self.u.shape[2])

    @property
    def dataset(self) -> str:
        """``id@version`` of the dataset this set came from, or ``""`` for a user's arrays."""
        return str(self.meta.get("dataset", ""))

    def params_dict(self, i: int) -> dict[str, Any]:
        return json.loads(self.params[i])

    def subset(self, index: np.ndarray | Sequence[int]) -> TrajectorySet:
        """Rows by position (not by id); statistics and metadata are kept."""
        idx = np.asarray(index, dtype=np.int64)
        return TrajectorySet(
            x=self.x[idx],
            u=self.u[idx],
            dt=self.dt[idx],
            ids=self.ids[idx],
            params=[self.params[i] for i in idx],
            stats=self.stats,
            meta=dict(self.meta),
            extra={k: v[idx] for k, v in self.extra.items()},
        )

    def select_ids(self, ids: Sequence[int] | np.ndarray) -> TrajectorySet:
        """Rows by trajectory id, in the order given; unknown ids are an error."""
        want = np.asarray(ids, dtype=np.int64)
        order = np.argsort(self.ids, kind="stable")
        pos = np.searchsorted(self.ids[order], want)
        pos = np.clip(pos, 0, len(order) - 1)
        found = self.ids[order][pos] == want
        if not np.all(found):
            missing = want[~found][:5].tolist()
            raise DataError(f"{self.dataset or 'trajectory set'}: unknown trajectory ids {missing}")
        return self.subset(order[pos])

    def windows(self, c: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Benchmark windows: ``x_ctx [N,c,d_x], u_ctx [N,c,d_u], u_future [N,m,d_u], x_future``."""
        if c + m > self.L:
            raise DataError(f"c + m = {c + m} exceeds the trajectory length L = {self.L}")
        return self.x[:, :c], self.u[:, :c], self.u[:, c : c + m], self.x[:, c : c + m]

    # ------------------------------------------------------------------ conversions
    def to_torch(self) -> dict[str, Any]:
        """Zero-copy torch tensors ``x``, ``u``, ``dt``, ``ids``."""
        import torch  # heavy; the data layer itself needs no torch

        return {
            "x": torch.from_numpy(self.x),
            "u": torch.from_numpy(self.u),
            "dt": torch.from_numpy(self.dt),
            "ids": torch.from_numpy(self.ids),
        }

    def to_hf(self):  # -> datasets.Dataset
        """A Hugging Face ``datasets.Dataset`` in the Parquet files' own layout, one row per trajectory.

        The same columns, dtypes and shapes as ``datasets.load_dataset("parquet", ...)`` gives for
        the files (docs/design.md): ``traj_id`` int64, ``x`` and ``u`` *flat* lists of ``L·d`` float32
        (row-major over time: ``np.reshape(row["x"], (L, d_x))``), ``dt`` float32, ``params``, then
        the extra columns (``source_file``, ``start_index``, ``f_support``, ...). Its ``split`` is the
        Hugging Face name of the set's split (`HF_SPLITS`: ``val`` → ``validation``), as in the cards.
        One view on both routes, so that code written against one works on the other."""
        import datasets  # optional: Hugging Face `datasets` is not a dependency of dynfm
        import pyarrow as pa  # the Parquet layout's types, built directly (no per-row Python lists)

        def flat(a: np.ndarray) -> pa.Array:  # [N, L, d] float32 -> fixed_size_list<float32, L·d>
            return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), a.shape[1] * a.shape[2])

        cols = {"traj_id": pa.array(np.asarray(self.ids, dtype=np.int64)), "x": flat(self.x), "u": flat(self.u),
                "dt": pa.array(np.asarray(self.dt, dtype=np.float32)),
                "params": pa.array(list(self.params), pa.string())}
        for name, v in self.extra.items():
            v = np.asarray(v)
            if v.dtype == object and len(v) and isinstance(v[0], np.ndarray):  # f_support, f_alpha: list<float32>
                cols[name] = pa.array([np.asarray(r, dtype=np.float32).reshape(-1) for r in v], pa.list_(pa.float32()))
            else:
                cols[name] = pa.array(v.tolist() if v.dtype == object else v)
        split = self.meta.get("split")
        return datasets.Dataset.from_dict(cols, split=HF_SPLITS.get(split, split) if split else None)

    def to_pandas(self, *, split: str | None = None):  # -> pandas.DataFrame
        """Long format, the way analysts work: one row per (trajectory, step).

        Columns: ``id``, ``step``, ``t`` (``step * dt``, seconds from the window's start), ``dt``,
        one column per state and per action — named by the dataset schema (``x``, ``theta``, …;
        ``x0…``/``u0…`` for a user's arrays) and prefixed ``u_`` where an action name repeats a
        state name — and ``split`` (``split=`` or the set's ``meta["split"]``). Per-trajectory
        columns of ``extra`` that are scalars (``source_file``, ``start_index``, …) are repeated on
        every row of their trajectory. pandas is imported here, not by the data layer."""
        import pandas as pd  # heavy; only this conversion needs it

        n, length = len(self), self.L
        schema = self.meta.get("schema") or {}
        xs = list(schema.get("state_names") or [])
        us = list(schema.get("action_names") or [])
        if len(xs) != self.d_x:
            xs = [f"x{i}" for i in range(self.d_x)]
        if len(us) != self.d_u:
            us = [f"u{i}" for i in range(self.d_u)]
        us = [f"u_{a}" if a in xs or a in ("id", "step", "t", "dt", "split") else a for a in us]
        steps = np.tile(np.arange(length, dtype=np.int64), n)
        dt = np.repeat(self.dt.astype(np.float64), length)
        cols: dict[str, Any] = {"id": np.repeat(self.ids, length), "step": steps, "t": steps * dt, "dt": dt}
        for j, name in enumerate(xs):
            cols[name] = self.x[:, :, j].reshape(-1)
        for j, name in enumerate(us):
            cols[name] = self.u[:, :, j].reshape(-1)
        for k, v in self.extra.items():
            arr = np.asarray(v)
            if arr.ndim == 1 and arr.shape[0] == n and k not in cols:
                cols[k] = np.repeat(arr, length)
        cols["split"] = split if split is not None else str(self.meta.get("split", ""))
        return pd.DataFrame(cols)

    def __repr__(self) -> str:
        name = self.dataset or "arrays"
        return f"TrajectorySet({name}, N={len(self)}, L={self.L}, d_x={self.d_x}, d_u={self.d_u})"


def compute_stats(x: np.ndarray, u: np.ndarray) -> dict[str, list[float]]:
    """Per-dimension mean and std (float64 accumulation) of states and actions."""
    xs = x.reshape(-1, x.shape[-1]).astype(np.float64)
    us = u.reshape(-1, u.shape[-1]).astype(np.float64)
    return {
        "x_mean": xs.mean(0).tolist(),
        "x_std": xs.std(0).tolist(),
        "u_mean": us.mean(0).tolist(),
        "u_std": us.std(0).tolist(),
    }
