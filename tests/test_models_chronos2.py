"""Chronos-2 through the library's real loading, prediction and fine-tuning code, offline: the
library's own tiny test model (Apache-2.0, read from the upstream mirror, never copied here),
zero-shot and a short fine-tuning through `dynfm bench run`; a missing weights folder says where
to get the weights. Needs the extra [chronos] (chronos-forecasting); skipped where it is not
installed (it is not part of [dev]: transformers and accelerate are a heavy install)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.models import get
from dynfm.models.chronos2 import WEIGHTS_ENV

REPO = Path(__file__).resolve().parents[1]
DUMMY = (
    "raw.githubusercontent.com/amazon-science/chronos-forecasting/95185d1336e5bfdf50374d44c06ad9e10b303144/"
    "test/dummy-chronos2-model"
)


@pytest.fixture
def dummy_model(mirror_dir: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    pytest.importorskip("chronos", reason="chronos-forecasting not installed: pip install -e '.[chronos]'")
    folder = mirror_dir / DUMMY
    if not (folder / "config.json").is_file():
        pytest.skip(f"Chronos-2's test model is not in the mirror ({folder})")
    monkeypatch.setenv(WEIGHTS_ENV, str(folder))
    return folder


def test_a_missing_weights_folder_says_where_to_get_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(WEIGHTS_ENV, raising=False)
    with pytest.raises(FileNotFoundError, match=r"DYNFM_CHRONOS2.*huggingface-cli download amazon/chronos-2"):
        get("chronos-2")
    with pytest.raises(FileNotFoundError, match=rf"{tmp_path}.*has no config.json"):
        get("chronos-2-ft", weights=str(tmp_path))


def test_zero_shot_and_fine_tuned_through_the_harness(
    dummy_model: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    from dynfm.cli import main

    raw = yaml.safe_load((REPO / "benchmark" / "smoke.yaml").read_text())
    raw.update(name="tiny", repeats=1, fractions=[1.0])
    raw["datasets"] = [{"id": "cartpole-fixed-zero@v1", "preset": "small", "max_test_windows": 20}]
    # a few large steps, so that fine-tuning visibly moves the tiny model's forecasts
    raw["budgets"] = {"chronos-2-ft": {"steps": 3, "train_batch_size": 8, "lr": 0.05}, "*": {}}
    bench = tmp_path / "benchmark"
    bench.mkdir()
    (bench / "tiny.yaml").write_text(yaml.safe_dump(raw))
    monkeypatch.setenv("DYNFM_BENCHMARK", str(bench))
    results = tmp_path / "results"
    recs = {}
    for model in ("chronos-2", "chronos-2-ft"):
        rc = main(
            [
                "bench",
                "run",
                "--model",
                model,
                "--protocol",
                "tiny",
                "--results-dir",
                str(results),
                "--no-progress",
                "--workers",
                "1",
                "--threads",
                "1",
            ]
        )
        assert rc == 0, capsys.readouterr()
        (recs[model],) = [json.loads(x) for x in (results / model / "results.jsonl").read_text().splitlines()]
        assert recs[model]["status"] == "ok" and np.isfinite(recs[model]["mse"]), recs[model].get("error")
    assert recs["chronos-2"]["fraction"] == 0.0 and recs["chronos-2-ft"]["fraction"] == 1.0
    assert recs["chronos-2-ft"]["fit"]["steps"] == 3 and recs["chronos-2-ft"]["fit"]["validated"]
    assert recs["chronos-2-ft"]["mse"] != recs["chronos-2"]["mse"]  # the fine-tuned copy forecasts differently
    assert main(["leaderboard", "validate", str(results)]) == 0
