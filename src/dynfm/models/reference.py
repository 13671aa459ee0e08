"""Reference predictors beyond the paper: a floor and a ceiling for the leaderboard.

* ``persistence`` repeats the last context state: any model worse than it has learnt nothing.
* ``parrot`` (context parroting): find the past context segment most similar to the latest one
  and copy what followed it, looping that continuation if the horizon is longer — a strong
  zero-shot baseline for (quasi-)periodic dynamics that uses no training data.
* ``oracle`` runs each window's true simulator (``dynfm.systems.simulator_from_params``) from the
  last context state with the given actions: the physical limit on a simulated dataset (only the
  noise in the last observed state and, for noisy data, process noise remain). It needs the
  per-window ``params`` (``needs_params = True``) and applies only where the dataset has a
  simulator.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from dynfm.data.trajectory import TrajectorySet
from dynfm.models.base import BuiltinModel, check_predict_inputs
from dynfm.systems import has_simulator, simulator_from_params


class Persistence(BuiltinModel):
    """``persistence``: ``x̂[c+i] = x[c-1]`` for every horizon step."""

    name = "persistence"
    kind = "reference"
    zero_shot = True
    published = True
    n_params = 0

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Nothing to learn."""

    def predict(self, x_ctx: np.ndarray, u_ctx: np.ndarray, u_future: np.ndarray) -> np.ndarray:
        x, _, uf = check_predict_inputs(x_ctx, u_ctx, u_future)
        return np.repeat(x[:, -1:], uf.shape[1], axis=1).astype(np.float32)


class Parrot(BuiltinModel):
    """``parrot``: context parroting with a motif of ``motif`` steps (states standardized per window).

    The candidate motifs are the context segments ``x[j-k:j]`` with ``k <= j <= c - exclude``
    (``exclude`` defaults to ``k``: no overlap with the query); the one nearest to the latest
    ``x[c-k:c]`` (Euclidean, each dimension divided by its context std) wins, and the forecast is
    ``x[j], x[j+1], …, x[c-1], x[j], …`` (period ``c - j``). With
    ``use_actions`` the actions join the match. Contexts of fewer than 3 steps fall back to
    persistence.
    """

    name = "parrot"
    kind = "reference"
    zero_shot = True
    published = True
    n_params = 0

    def __init__(self, motif: int = 4, use_actions: bool = False, exclude: int | None = None) -> None:
        if int(motif) < 1:
            raise ValueError(f"parrot: motif must be >= 1, got {motif}")
        if exclude is not None and int(exclude) < 1:
            raise ValueError(f"parrot: exclude must be >= 1, got {exclude}")
        self.motif = int(motif)
        self.use_actions = bool(use_actions)
        self.exclude = None if exclude is None else int(exclude)

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Nothing to learn: parroting only reads the context."""

    def predict(self, x_ctx: np.ndarray, u_ctx: np.ndarray, u_future: np.ndarray) -> np.ndarray:
        x, u, uf = check_predict_inputs(x_ctx, u_ctx, u_future)
        b, c, _ = x.shape
        m = uf.shape[1]
        if c < 3:
            return np.repeat(x[:, -1:], m, axis=1).astype(np.float32)
        k = min(self.motif, c - 2)
        z = np.concatenate([x, u], axis=-1) if self.use_actions else x
        z = (z - z.mean(1, keepdims=True)) / np.maximum(z.std(1, keepdims=True), 1e-8)
        query = z[:, c - k :]  # [B, k, d]
        # Candidate motif z[j-k:j] is followed by x[j]. Ends closer than `exclude` to the query (a
        # Theiler window) are skipped: on smooth data the one-step-shifted segment is always the
        # nearest, and copying from it (period 1) would only reproduce persistence.
        gap = self.exclude if self.exclude is not None else k
        last = c - gap if c - gap >= k else c - 1
        ends = np.arange(k, last + 1)
        segs = np.stack([z[:, j - k : j] for j in ends], axis=1)  # [B, J, k, d]
        dist = ((segs - query[:, None]) ** 2).sum(axis=(2, 3))
        j = ends[np.argmin(dist, axis=1)]  # [B]
        period = c - j
        steps = j[:, None] + (np.arange(m)[None, :] % period[:, None])  # [B, m]
        return np.take_along_axis(x, steps[..., None], axis=1).astype(np.float32)


def _has_simulator(meta: Mapping[str, Any]) -> bool:
    v = meta.get("has_simulator")
    if v is not None:
        return bool(v)
    return False


class Oracle(BuiltinModel):
    """``oracle``: the true one-step simulator of each window, rolled out from the last context state.

    ``predict(..., params=[json per window], extra=...)``: ``extra`` carries per-window arrays that
    live outside ``params`` — for the RKHS corpora ``f_support`` and ``f_alpha`` (and ``d_x`` for
    padded rows) — either as a mapping ``name -> sequence over windows`` (the layout of
    ``TrajectorySet.extra``) or as one mapping per window. They may also sit inside ``params``.
    """

    name = "oracle"
    kind = "reference"
    zero_shot = True
    published = True
    needs_params = True
    n_params = 0

    def applies_to(self, meta: Mapping[str, Any]) -> bool:
        """Only simulated datasets: the card says ``has_simulator: true`` (real rigs have none)."""
        return _has_simulator(meta)

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        """Nothing to learn: the simulator is known."""

    @staticmethod
    def _extra_for(extra: Any, i: int, n: int) -> dict[str, Any]:
        if extra is None:
            return {}
        if isinstance(extra, Mapping):
            out = {}
            for key, col in extra.items():
                if len(col) != n:
                    raise ValueError(f"oracle: extra[{key!r}] has {len(col)} entries for {n} windows")
                out[key] = col[i]
            return out
        if isinstance(extra, Sequence):
            if len(extra) != n:
                raise ValueError(f"oracle: extra has {len(extra)} entries for {n} windows")
            return dict(extra[i])
        raise ValueError(
            f"oracle: extra must be a mapping of columns or a list of mappings, got {type(extra).__name__}"
        )

    def predict(
        self,
        x_ctx: np.ndarray,
        u_ctx: np.ndarray,
        u_future: np.ndarray,
        *,
        params: Sequence[str | Mapping[str, Any]] | None = None,
        extra: Any = None,
    ) -> np.ndarray:
        x, u, uf = check_predict_inputs(x_ctx, u_ctx, u_future)
        b, c, dx = x.shape
        m = uf.shape[1]
        if params is None or len(params) != b:
            got = "none" if params is None else len(params)
            raise ValueError(f"oracle: needs params=[one JSON string per window] ({b} windows), got {got}")
        # Actions that drive steps c-1 -> c, …, c+m-2 -> c+m-1: the last context action, then the future ones.
        acts = np.concatenate([u[:, -1:], uf[:, : m - 1]], axis=1)
        out = np.empty((b, m, dx), dtype=np.float32)
        for i in range(b):
            p = json.loads(params[i]) if isinstance(params[i], str) else dict(params[i])
            ex = self._extra_for(extra, i, b)
            true_dx = int(ex.pop("d_x", p.get("d_x", dx)))
            try:
                step = simulator_from_params(p, **ex)
            except KeyError as exc:
                if not has_simulator(p):  # an unknown kind stays the registry's KeyError
                    raise
                raise ValueError(
                    f"oracle: window {i} (kind {p.get('kind')!r}) needs {exc} beyond params; pass the dataset's "
                    "per-row columns as extra={'f_support': ..., 'f_alpha': ..., 'd_x': ...}"
                ) from exc
            s = x[i : i + 1, -1, :true_dx].astype(np.float64)
            for t in range(m):
                s = np.asarray(step(s, acts[i : i + 1, t].astype(np.float64)), dtype=np.float64).reshape(1, -1)[
                    :, :true_dx
                ]
                out[i, t, :true_dx] = s[0]
            out[i, :, true_dx:] = 0.0
        if not np.all(np.isfinite(out)):
            raise RuntimeError("oracle: the simulator produced NaN/inf (unstable parameters?)")
        return out
