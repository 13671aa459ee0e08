"""Toy data and toy predictors for the harness and leaderboard tests (no tests here).

The runner must be tested without the real datasets and models, on data small enough that a
whole matrix takes a second: a loader with the signature of ``dynfm.load_dataset`` that builds
a linear system from a seed, and predictors that behave well or badly on purpose. This file is
also used as a model file (``tests/test_harness_toys.py:Good``) — the same way a user submits.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from dynfm.data.trajectory import TrajectorySet

L, DX, DU = 12, 2, 1
SIZES = {"train": 40, "val": 8, "test": 20}
A = np.array([[0.95, 0.1], [-0.1, 0.95]], dtype=np.float32)
B = np.array([[0.0], [0.1]], dtype=np.float32)
VERSIONS = {"toy-a@v1": "a1", "toy-b@v1": "b1"}  # what "the current manifest" hashes are made of


def toy_sha(spec: str, preset: str | None = None, salt: str | None = None) -> str:
    return hashlib.sha256(f"{spec}|{preset}|{salt or VERSIONS.get(spec, '')}".encode()).hexdigest()


def _simulate(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = np.zeros((n, L, DX), dtype=np.float32)
    u = rng.normal(0, 1, (n, L, DU)).astype(np.float32)
    x[:, 0] = rng.normal(0, 1, (n, DX))
    for k in range(L - 1):
        x[:, k + 1] = x[:, k] @ A.T + u[:, k] @ B.T
    return x, u


def toy_loader(
    spec: str,
    split: str = "train",
    *,
    fraction: float | None = None,
    repeat: int | None = None,
    preset: str | None = None,
    **_: object,
) -> TrajectorySet:
    """Same signature and semantics as ``dynfm.load_dataset`` for two fake datasets."""
    if spec not in VERSIONS:
        raise KeyError(f"unknown dataset {spec!r}")
    base = {"toy-a@v1": 0, "toy-b@v1": 100}[spec] + {"train": 0, "val": 1, "test": 2}[split]
    x, u = _simulate(SIZES[split], base)
    ids = np.arange(SIZES[split]) + 1000 * {"train": 0, "val": 1, "test": 2}[split]
    params = [json.dumps({"kind": "linear", "i": int(i)}) for i in ids]
    ts = TrajectorySet.from_arrays(
        x,
        u,
        0.1,
        ids=ids,
        params=params,
        meta={"dataset": spec, "manifest_sha256": toy_sha(spec, preset), "split": split},
    )
    pool_x, pool_u = _simulate(SIZES["train"], base - {"train": 0, "val": 1, "test": 2}[split])
    from dynfm.data.trajectory import compute_stats

    ts.stats = compute_stats(pool_x, pool_u)
    if fraction is not None and fraction < 1.0:
        k = max(1, round(fraction * len(ts)))
        rng = np.random.default_rng([int(fraction * 1e6), int(repeat or 0)])
        ts = ts.subset(np.sort(rng.choice(len(ts), size=k, replace=False)))
    return ts


def protocol_yaml(name: str = "toy", **over: object) -> str:
    """A protocol over the two toy datasets; ``over`` replaces top-level fields (YAML snippets)."""
    fields = {
        "name": name,
        "c": "6",
        "m": "6",
        "fractions": "[0.25, 1.0]",
        "repeats": "2",
        "timeouts": "{fit_s: 5, predict_s: 3}",
        "batch_size": "7",
        "datasets": "\n  - {id: toy-a@v1}\n  - {id: toy-b@v1}",
        "budgets": "{good: {scale: 1.0}, '*': {}}",
    }
    fields.update({k: str(v) for k, v in over.items()})
    return "\n".join(f"{k}: {v}" for k, v in fields.items()) + "\n"


def write_protocol(folder: Path, name: str = "toy", **over: object) -> Path:
    path = Path(folder) / f"{name}.yaml"
    path.write_text(protocol_yaml(name, **over))
    return path


# ----------------------------------------------------------------------------- predictors
class Good:
    """Persistence plus the mean step of the training set: trains, deterministic, cheap."""

    name = "good"
    kind = "from-scratch"

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = scale
        self.delta = np.zeros(DX)
        self.n_params = DX

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        assert len(val) > 0
        self.delta = np.diff(train.x, axis=1).mean((0, 1)) * self.scale if len(train) else np.zeros(DX)

    def predict(self, x_ctx: np.ndarray, u_ctx: np.ndarray, u_future: np.ndarray) -> np.ndarray:
        steps = np.arange(1, u_future.shape[1] + 1)[None, :, None]
        return x_ctx[:, -1:, :] + steps * self.delta[None, None, :]


class ZeroShot:
    """A zero-shot model: fit must get no training data."""

    name = "zs"
    kind = "zero-shot"
    pretraining_data = ["toy-corpus"]

    def fit(self, train: TrajectorySet, val: TrajectorySet, *, seed: int) -> None:
        assert len(train) == 0 and len(val) == 0, "a zero-shot model was given training data"

    def predict(self, x_ctx: np.ndarray, u_ctx: np.ndarray, u_future: np.ndarray) -> np.ndarray:
        return np.repeat(x_ctx[:, -1:, :] * 0.9, u_future.shape[1], axis=1)


class WrongShape(Good):
    name = "wrongshape"

    def predict(self, x_ctx, u_ctx, u_future):  # noqa: ANN001, ANN201
        out = super().predict(x_ctx, u_ctx, u_future)
        return np.concatenate([out, out[..., :1]], axis=-1)  # [B, m, d_x + 1]


class ReturnsNaN(Good):
    name = "nans"

    def predict(self, x_ctx, u_ctx, u_future):  # noqa: ANN001, ANN201
        out = super().predict(x_ctx, u_ctx, u_future).copy()
        out[0, -1, 0] = np.nan
        return out


class Raises(Good):
    name = "raises"

    def fit(self, train, val, *, seed):  # noqa: ANN001, ANN201
        raise RuntimeError("deliberate failure in fit")


class Hangs(Good):
    name = "hangs"

    def predict(self, x_ctx, u_ctx, u_future):  # noqa: ANN001, ANN201
        time.sleep(3600)


class Dies(Good):
    name = "dies"

    def fit(self, train, val, *, seed):  # noqa: ANN001, ANN201
        import os

        os._exit(3)


class FlakyOnB(Good):
    """Raises on toy-b only: the matrix must go on with toy-a."""

    name = "flaky"

    def fit(self, train, val, *, seed):  # noqa: ANN001, ANN201
        if train.meta.get("dataset") == "toy-b@v1":
            raise ValueError("cannot do toy-b")
        super().fit(train, val, seed=seed)


class OnlyA:
    """A reference model that applies to toy-a only and needs the true parameters."""

    name = "onlya"
    kind = "reference"
    needs_params = True

    def applies_to(self, meta: dict) -> bool:
        return meta.get("dataset") == "toy-a@v1"

    def fit(self, train, val, *, seed):  # noqa: ANN001, ANN201
        pass

    def predict(self, x_ctx, u_ctx, u_future, params=None):  # noqa: ANN001, ANN201
        assert params is not None and len(params) == x_ctx.shape[0]
        x = x_ctx[:, -1].astype(np.float64)
        u = np.concatenate([u_ctx[:, -1:], u_future[:, :-1]], axis=1)  # x[k+1] = f(x[k], u[k])
        out = []
        for k in range(u.shape[1]):
            x = x @ A.T + u[:, k] @ B.T
            out.append(x)
        return np.stack(out, 1)


class NoPredict:
    name = "nopredict"

    def fit(self, train, val, *, seed):  # noqa: ANN001, ANN201
        pass


def write_user_model(folder: Path) -> Path:
    """The dozen-line model of docs/submitting.md, taken from the page itself so the docs cannot rot."""
    doc = (Path(__file__).resolve().parents[1] / "docs" / "submitting.md").read_text()
    code = doc.split("```python\n", 1)[1].split("```", 1)[0]
    assert "class LastValue" in code and len(code.strip().splitlines()) <= 14
    path = Path(folder) / "my_model.py"
    path.write_text(code)
    return path


class Scaled(Good):
    """`Good` whose learned step is scaled (budget kwarg): a family of models of graded quality."""

    name = "scaled"

    def fit(self, train, val, *, seed):  # noqa: ANN001, ANN201
        super().fit(train, val, seed=seed)
        rng = np.random.default_rng(seed)
        self.delta = self.delta + rng.normal(0, 0.02 * (1.0 - self.scale) + 1e-3, DX)


LEADERBOARD_BUDGETS = "{lr: {scale: 0.0}, fnn: {scale: 0.5}, st: {scale: 0.7}, fm-ft: {scale: 1.0}, '*': {}}"


def make_results(root: Path) -> tuple[Path, Path]:
    """A results folder with lr, fnn, st, fm-ft, fm-pre and a reference, on the toy protocol.

    Returns (benchmark dir holding toy.yaml, results dir). Set ``DYNFM_BENCHMARK`` to the first
    so that validation finds the protocol by name.
    """
    from dynfm.harness.protocol_files import load_protocol
    from dynfm.harness.runner import run_benchmark

    bench = Path(root) / "benchmark"
    bench.mkdir(parents=True, exist_ok=True)
    proto = load_protocol(write_protocol(bench, budgets=LEADERBOARD_BUDGETS, repeats=3))
    results = Path(root) / "results"
    toys = str(Path(__file__))
    for name in ("lr", "fnn", "st", "fm-ft"):
        kind = "fine-tuned" if name == "fm-ft" else "from-scratch"
        run_benchmark(
            f"{toys}:Scaled",
            proto,
            results_dir=results,
            name=name,
            kind=kind,
            progress=False,
            loader=toy_loader,
            workers=2,
            submission_overrides={"pretraining_data": ["toy-corpus"]} if name == "fm-ft" else None,
        )
    run_benchmark(f"{toys}:ZeroShot", proto, results_dir=results, name="fm-pre", progress=False, loader=toy_loader)
    run_benchmark(f"{toys}:OnlyA", proto, results_dir=results, name="oracle", progress=False, loader=toy_loader)
    return bench, results
