"""Splits and results as pandas DataFrames: `TrajectorySet.to_pandas` and `dynfm.harness.load_results`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from dynfm.data.trajectory import TrajectorySet
from dynfm.harness import load_results
from dynfm.harness.results_file import ResultsFile


def test_to_pandas_is_long_format_named_by_the_schema() -> None:
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=(3, 5, 2)), rng.normal(size=(3, 5, 1))
    ts = TrajectorySet.from_arrays(x, u, 0.05, ids=[7, 8, 9],
                                   meta={"schema": {"state_names": ["q", "q_dot"], "action_names": ["q"]},
                                         "split": "test"})
    ts.extra["source_file"] = np.array(["a.csv", "b.csv", "c.csv"], dtype=object)
    df = ts.to_pandas()
    assert list(df.columns) == ["id", "step", "t", "dt", "q", "q_dot", "u_q", "source_file", "split"]
    assert len(df) == 3 * 5 and set(df["split"]) == {"test"}
    row = df[(df["id"] == 8) & (df["step"] == 3)].iloc[0]
    assert row["q_dot"] == pytest.approx(float(ts.x[1, 3, 1])) and row["u_q"] == pytest.approx(float(ts.u[1, 3, 0]))
    assert row["t"] == pytest.approx(3 * 0.05, rel=1e-6) and row["source_file"] == "b.csv"
    # a user's arrays have no schema: numbered columns; the split can be given
    plain = TrajectorySet.from_arrays(x, u, 0.1).to_pandas(split="train")
    assert {"x0", "x1", "u0"} <= set(plain.columns) and set(plain["split"]) == {"train"}


def test_to_pandas_of_a_loaded_split() -> None:
    import dynfm

    ts = dynfm.load_dataset("cartpole-random-pink@v1", split="val", preset="small", progress=False)
    df = ts.to_pandas()
    assert {"x", "x_dot", "theta", "theta_dot", "force", "split"} <= set(df.columns)
    assert len(df) == len(ts) * ts.L and set(df["split"]) == {"val"}
    assert df.groupby("id").size().eq(ts.L).all()


def _record(model: str, dataset: str, repeat: int, **extra: object) -> dict:
    return {"model": model, "dataset": dataset, "protocol": "p", "fraction": 1.0, "repeat": repeat,
            "mse": 0.1 * (repeat + 1), "mse_per_step": [0.1, 0.2], "status": "ok", **extra}


def test_load_results_one_row_per_run_every_field(tmp_path: Path) -> None:
    a, b = tmp_path / "results" / "a", tmp_path / "results" / "b"
    a.mkdir(parents=True)
    b.mkdir()
    ResultsFile(a / "results.jsonl").append(_record("a", "d@v1", 0))
    ResultsFile(a / "results.jsonl").append(_record("a", "d@v1", 1, train_dataset="e@v1"))
    ResultsFile(b / "results.jsonl").append(_record("b", "d@v1", 0, fit={"steps": 3}))
    (tmp_path / "results" / "notes").mkdir()  # not a results folder: ignored
    df = load_results(tmp_path / "results")
    assert len(df) == 3 and list(df["submission"]) == ["a", "a", "b"] and list(df["line"]) == [1, 2, 1]
    assert {"model", "dataset", "mse", "mse_per_step", "train_dataset", "fit"} <= set(df.columns)
    assert df.loc[1, "train_dataset"] == "e@v1" and df.loc[0, "mse_per_step"] == [0.1, 0.2]
    assert df.groupby("model")["mse"].median().to_dict() == pytest.approx({"a": 0.15, "b": 0.1})
    assert len(load_results(a)) == 2 and len(load_results(b / "results.jsonl")) == 1


def test_load_results_skips_a_cut_line_and_names_a_bad_one(tmp_path: Path) -> None:
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(_record("a", "d@v1", 0)) + "\n" + '{"model": "a", "dat')
    assert len(load_results(path)) == 1  # a killed write, which the runner repairs
    path.write_text("{not json}\n")
    with pytest.raises(ValueError, match=r"results.jsonl: line 1 is not valid JSON"):
        load_results(path)
    with pytest.raises(FileNotFoundError, match="no such results file or folder"):
        load_results(tmp_path / "nope")
