"""End to end on the real data layer and built-in models: bench run → validate → build, via `dynfm`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.cli import main
from dynfm.harness.protocol_files import load_protocol
from dynfm.harness.run_data import Cell, DataCache

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def tiny_protocol(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The smoke protocol cut to one simulated dataset, so the test takes seconds."""
    raw = yaml.safe_load((REPO / "benchmark" / "smoke.yaml").read_text())
    raw["name"] = "tiny"
    raw["repeats"] = 2
    raw["datasets"] = [{"id": "cartpole-fixed-zero@v1", "preset": "small", "max_test_windows": 50}]
    bench = tmp_path / "benchmark"
    bench.mkdir()
    (bench / "tiny.yaml").write_text(yaml.safe_dump(raw))
    monkeypatch.setenv("DYNFM_BENCHMARK", str(bench))
    return bench / "tiny.yaml"


def test_cached_subsets_equal_load_dataset(tiny_protocol: Path) -> None:
    import dynfm

    proto = load_protocol(tiny_protocol)
    d = proto.datasets[0]
    cache = DataCache(progress=False)
    for f in (0.1, 1.0):
        for r in (0, 1):
            mine = cache.train_subset(d, f, r)
            ref = dynfm.load_dataset(d.id, "train", fraction=f, repeat=r, preset=d.preset, progress=False)
            assert np.array_equal(mine.ids, ref.ids) and np.array_equal(mine.x, ref.x)
            assert mine.meta["fraction"] == f and mine.meta["repeat"] == r


def test_bench_run_validate_build(tiny_protocol: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    results = tmp_path / "results"
    for model in ("lr", "persistence", "oracle"):
        rc = main(["bench", "run", "--model", model, "--protocol", "tiny", "--results-dir", str(results),
                   "--no-progress"])
        assert rc == 0, capsys.readouterr()
    lr = [json.loads(x) for x in (results / "lr" / "results.jsonl").read_text().splitlines()]
    assert len(lr) == 4 and all(r["status"] == "ok" and r["n_test"] == 50 for r in lr)
    assert all(r["dataset"] == "cartpole-fixed-zero@v1" and r["preset"] == "small" for r in lr)
    (oracle,) = [json.loads(x) for x in (results / "oracle" / "results.jsonl").read_text().splitlines()]
    (pers,) = [json.loads(x) for x in (results / "persistence" / "results.jsonl").read_text().splitlines()]
    assert oracle["fraction"] == 0.0 and oracle["mse"] < 1e-3 * pers["mse"]  # the true simulator
    # rerun: nothing to do
    assert main(["bench", "run", "--model", "lr", "--protocol", "tiny", "--results-dir", str(results),
                 "--no-progress"]) == 0
    assert "4 already done, nothing new" in capsys.readouterr().out
    assert main(["leaderboard", "validate", str(results)]) == 0
    assert capsys.readouterr().out.count(": valid (") == 3
    out = tmp_path / "board"
    assert main(["leaderboard", "build", "--results-dir", str(results), "--out", str(out), "--strict"]) == 0
    readme = (out / "README.md").read_text()
    assert "### cartpole-fixed-zero@v1+small" in readme and "| lr | from-scratch |" in readme
    # a stale record makes --strict refuse lr and leave the board as it was
    lines = (results / "lr" / "results.jsonl").read_text().splitlines()
    stale = {**json.loads(lines[0]), "protocol_sha256": "0" * 64}
    (results / "lr" / "results.jsonl").write_text("\n".join([json.dumps(stale), *lines[1:]]) + "\n")
    assert main(["leaderboard", "build", "--results-dir", str(results), "--out", str(out), "--strict"]) == 1
    assert "nothing written" in capsys.readouterr().err and (out / "README.md").read_text() == readme
    (results / "lr" / "results.jsonl").write_text("\n".join(lines) + "\n")
    assert main(["plot", "mse-range", "--dataset", "cartpole-fixed-zero", "--results", str(results),
                 "--out", str(tmp_path / "f.png")]) == 0


def test_cli_errors_name_the_problem(tiny_protocol: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rc = main(["bench", "run", "--model", str(REPO / "tests" / "test_harness_toys.py"), "--protocol", "tiny",
               "--results-dir", str(tmp_path)])
    assert rc == 2 and "a file needs the class to use" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nc: 32\n")
    rc = main(["bench", "run", "--model", "lr", "--protocol", str(bad), "--results-dir", str(tmp_path)])
    assert rc == 2 and "bad.yaml: field 'm': is required" in capsys.readouterr().err


def test_ip02_fewshot_trains_on_one_run_and_tests_on_the_others(
    tmp_path: Path, mirror_dir: Path, capsys: pytest.CaptureFixture
) -> None:
    """The few-shot protocol on the real IP02 recordings: lr sees the training run only."""
    import dynfm

    proto = load_protocol(REPO / "benchmark" / "ip02-fewshot.yaml")
    d = proto.datasets[0]
    cache = DataCache(progress=False)
    data = cache.run_data(proto, Cell(d, 1.0, 0, 0), zero_shot=False)
    train = dynfm.load_dataset(d.id, "fewshot-train", progress=False)
    test = dynfm.load_dataset(d.id, "fewshot-test", progress=False)
    assert np.array_equal(data.train.ids, train.ids) and data.x_future.shape[0] == len(test)
    assert not set(train.ids) & set(test.ids)
    results = tmp_path / "results"
    for model in ("lr", "persistence"):
        rc = main(["bench", "run", "--model", model, "--protocol", str(REPO / "benchmark" / "ip02-fewshot.yaml"),
                   "--results-dir", str(results), "--no-progress"])
        assert rc == 0, capsys.readouterr()
    lr = [json.loads(x) for x in (results / "lr" / "results.jsonl").read_text().splitlines()]
    assert len(lr) == proto.repeats and all(r["status"] == "ok" and r["n_test"] == len(test) for r in lr)
    (pers,) = [json.loads(x) for x in (results / "persistence" / "results.jsonl").read_text().splitlines()]
    assert pers["fraction"] == 0.0 and pers["n_test"] == len(test)
    assert all("example" not in r for r in lr + [pers])  # recorded data: no stored windows
    assert main(["leaderboard", "validate", str(results)]) == 0


def test_records_carry_the_checkpoint_and_validate_refuses_a_mix(
    tiny_protocol: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """fm-pre's records name the weights they used; two checkpoints in one protocol are refused."""
    import torch

    from dynfm.networks import model_folder as ckpt
    from dynfm.networks.transformer import DynTransformer, TransformerConfig

    tiny = TransformerConfig(d_model=16, n_layers=2, n_heads=2, d_ff=32)
    torch.manual_seed(0)
    ckpt.save_model(tmp_path / "w", DynTransformer(tiny).state_dict(), tiny.to_dict())
    sha = ckpt.read_config(tmp_path / "w")["weights"]["sha256"]
    monkeypatch.setenv("DYNFM_FM_PRE", str(tmp_path / "w"))
    results = tmp_path / "results"
    assert main(["bench", "run", "--model", "fm-pre", "--protocol", "tiny", "--results-dir", str(results),
                 "--no-progress"]) == 0
    path = results / "fm-pre" / "results.jsonl"
    (rec,) = [json.loads(x) for x in path.read_text().splitlines()]
    assert rec["status"] == "ok" and rec["checkpoint_sha256"] == sha
    assert main(["leaderboard", "validate", str(results)]) == 0
    capsys.readouterr()
    lines = path.read_text().splitlines()
    other = json.loads(lines[0])
    other["checkpoint_sha256"] = "0" * 64
    other["repeat"], other["seed"] = 1, 1  # stands in for a run made later with other weights
    path.write_text(lines[0] + "\n" + json.dumps(other) + "\n")
    assert main(["leaderboard", "validate", str(results)]) == 1
    assert "runs used different pretrained checkpoints" in capsys.readouterr().out
