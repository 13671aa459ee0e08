"""Transfer protocols: train (and validate) on one dataset, test on another of the same schema."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.cli import main
from dynfm.harness.protocol import ProtocolError, parse_protocol
from dynfm.harness.protocol_datasets import check_datasets
from dynfm.harness.protocol_files import load_protocol
from dynfm.harness.results_file import ResultsFile

REPO = Path(__file__).resolve().parents[1]
BASE = {"name": "t", "c": 8, "m": 8, "fractions": [1.0], "repeats": 1}


def write_rig(folder: Path, *, n_runs: int, hz: float = 50.0, n: int = 240, seed: int = 0) -> Path:
    """CSV recordings of a driven, damped cart-pole-like rig (one run per file), columns as a lab logs them."""
    folder.mkdir(parents=True, exist_ok=True)
    dt = 1.0 / hz
    for r in range(n_runs):
        rng = np.random.default_rng(seed + r)
        s = np.zeros(4)
        rows = ["time,cart_pos,cart_vel,pend_pos,pend_vel,force"]
        for i in range(n):
            f = float(np.sin(0.1 * i * dt * hz / 50 * (1 + r)) + 0.1 * rng.normal())
            rows.append(f"{i * dt:.5f},{s[0]:.6f},{s[1]:.6f},{s[2]:.6f},{s[3]:.6f},{f:.6f}")
            acc = f - 0.5 * s[1]
            s[1] += dt * acc
            s[0] += dt * s[1]
            s[3] += dt * (-9.8 * np.sin(s[2]) - 0.1 * s[3] - acc * np.cos(s[2]))
            s[2] += dt * s[3]
        (folder / f"run{r:02d}.csv").write_text("\n".join(rows) + "\n")
    return folder


SCHEMA_FLAGS = ["--time", "time", "--states", "cart_pos,cart_vel,pend_pos,pend_vel", "--actions", "force",
                "--state-names", "x,x_dot,theta,theta_dot", "--state-units", "m,m/s,rad,rad/s",
                "--action-names", "force", "--action-units", "N"]


def import_rig(folder: Path, dataset_id: str, *extra: str) -> None:
    assert main(["datasets", "import", str(folder), "--id", dataset_id, *SCHEMA_FLAGS, "--L", "32",
                 "--stride", "16", "--quiet", *extra]) == 0


@pytest.fixture
def home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A private ``$DYNFM_HOME``: imports go to its user definitions folder, builds to its cache."""
    h = tmp_path / "home"
    monkeypatch.setenv("DYNFM_HOME", str(h))
    monkeypatch.delenv("DYNFM_DATASETS", raising=False)
    return h


# ----------------------------------------------------------------------------- the protocol format
def test_transfer_entries_parse_and_are_hashed() -> None:
    plain = parse_protocol({**BASE, "datasets": [{"id": "rig-b@v1"}]}, "p.yaml")
    assert not plain.datasets[0].transfer and plain.datasets[0].train_source is plain.datasets[0]
    short = parse_protocol({**BASE, "datasets": [{"id": "rig-b@v1", "train_on": "rig-a@v1"}]}, "p.yaml")
    long = parse_protocol({**BASE, "datasets": [{"id": "rig-b@v1", "train_on": {"id": "rig-a@v1"}}]}, "p.yaml")
    assert short.sha256 == long.sha256 != plain.sha256
    e = short.datasets[0]
    assert e.transfer and e.key == "rig-b@v1" and e.train_source.id == "rig-a@v1" and e.dt_tolerance == 0.02
    other = parse_protocol(
        {**BASE, "datasets": [{"id": "rig-b@v1", "train_on": {"id": "rig-a@v1", "preset": "small"},
                               "dt_tolerance": 0.05}]}, "p.yaml")
    assert other.sha256 != short.sha256 and other.datasets[0].train_source.preset == "small"


@pytest.mark.parametrize(
    ("entry", "message"),
    [
        ({"id": "b@v1", "train_on": "a"}, r"field 'datasets\[0\].train_on.id': must be a dataset id pinned"),
        ({"id": "b@v1", "train_on": {"id": "a@v1", "split": "x"}}, r"field 'datasets\[0\].train_on.split': unknown"),
        ({"id": "b@v1", "train_on": 3}, r"field 'datasets\[0\].train_on': must be a dataset id"),
        ({"id": "b@v1", "dt_tolerance": 0.1}, r"field 'datasets\[0\].dt_tolerance': applies to a transfer entry"),
        ({"id": "b@v1", "train_on": "a@v1", "dt_tolerance": 1.5}, r"'datasets\[0\].dt_tolerance': a relative"),
        ({"id": "b@v1", "train_on": "b@v1"}, r"field 'datasets\[0\].train_on': names the dataset tested on"),
    ],
)
def test_bad_transfer_entries_name_the_field(entry: dict, message: str) -> None:
    with pytest.raises(ProtocolError, match=message):
        parse_protocol({**BASE, "datasets": [entry]}, "p.yaml")


# ----------------------------------------------------------------------------- schemas, before any run
def test_the_two_hardware_cartpoles_do_not_share_a_schema(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """cartpole-hw logs a normalized command Q (unit 1) at 50 Hz, cartpole-ip02-hw a force in N at 100 Hz."""
    path = tmp_path / "hw.yaml"
    path.write_text(yaml.safe_dump({**BASE, "name": "hw", "datasets": [
        {"id": "cartpole-ip02-hw@v1", "train_on": "cartpole-hw@v1"}]}))
    with pytest.raises(ProtocolError) as exc:
        check_datasets(load_protocol(path))
    msg = str(exc.value)
    assert msg.startswith(f"{path}: field 'datasets[0].train_on': ") and "schema.action_names" in msg
    assert str(REPO / "datasets" / "cartpole-hw" / "config.yaml") in msg
    assert str(REPO / "datasets" / "cartpole-ip02-hw" / "config.yaml") in msg
    results = tmp_path / "results"
    assert main(["bench", "run", "--model", "lr", "--protocol", str(path), "--results-dir", str(results),
                 "--no-progress"]) == 2
    assert "schema.action_names" in capsys.readouterr().err
    assert not results.exists()  # nothing written


def test_unknown_datasets_and_presets_name_the_field(tmp_path: Path) -> None:
    for entry, fld in (({"id": "no-such-rig@v1"}, "datasets[0].id"),
                       ({"id": "cartpole-hw@v1", "preset": "tiny"}, "datasets[0].preset"),
                       ({"id": "cartpole-hw@v1", "train_on": "no-such-rig@v1"}, "datasets[0].train_on"),
                       ({"id": "cartpole-hw@v9"}, "datasets[0].id")):
        p = parse_protocol({**BASE, "datasets": [entry]}, "p.yaml")
        with pytest.raises(ProtocolError, match="^" + re.escape(f"p.yaml: field '{fld}': ")):
            check_datasets(p)


def test_the_shipped_transfer_protocol_pairs_two_datasets_of_one_schema() -> None:
    p = load_protocol("transfer-cartpole-sim")
    check_datasets(p)
    (e,) = p.datasets
    assert e.transfer and e.id == "cartpole-fixed-zero@v1" and e.train_id == "cartpole-random-pink@v1"


# ----------------------------------------------------------------------------- end to end on imported rigs
USER_MODEL = '''
import numpy as np


class TrainedOnA:
    """Refuses to fit on anything but rig lab-a: proves the harness hands it the train_on dataset."""
    name = "trained-on-a"

    def fit(self, train, val, *, seed):
        assert train.meta["dataset"] == "lab-a@v1", train.meta["dataset"]
        assert val.meta["dataset"] == "lab-a@v1" and len(train) > 0
        self.mean_step = np.mean(np.diff(train.x, axis=1), axis=(0, 1))

    def predict(self, x_ctx, u_ctx, u_future):
        steps = np.arange(1, u_future.shape[1] + 1)[None, :, None]
        return x_ctx[:, -1:, :] + steps * self.mean_step
'''


def test_a_transfer_protocol_end_to_end_on_recordings_written_here(
    tmp_path: Path, home: Path, capsys: pytest.CaptureFixture
) -> None:
    import_rig(write_rig(tmp_path / "lab-a", n_runs=6, seed=0), "lab-a", "--val-runs", "1", "--test-runs", "1")
    import_rig(write_rig(tmp_path / "lab-b", n_runs=3, seed=50), "lab-b", "--split-by", "test")
    (tmp_path / "my_model.py").write_text(USER_MODEL)
    proto = tmp_path / "a-to-b.yaml"
    proto.write_text(yaml.safe_dump({
        "name": "a-to-b", "description": "train on lab-a, test on lab-b", "c": 12, "m": 12, "fractions": [1.0],
        "repeats": 2, "datasets": [{"id": "lab-b@v1", "train_on": "lab-a@v1"}], "budgets": {"*": {}},
    }))
    results = tmp_path / "results"
    for model in (f"{tmp_path / 'my_model.py'}:TrainedOnA", "persistence"):
        assert main(["bench", "run", "--model", model, "--protocol", str(proto), "--results-dir", str(results),
                     "--no-progress"]) == 0
    capsys.readouterr()
    published = {d: home / "definitions" / d / "v1" / "manifest.json" for d in ("lab-a", "lab-b")}
    sha = {d: hashlib.sha256(p.read_bytes()).hexdigest() for d, p in published.items()}
    trained = ResultsFile(results / "trained-on-a" / "results.jsonl").read()
    assert [r["status"] for r in trained] == ["ok", "ok"] and [r["repeat"] for r in trained] == [0, 1]
    for r in trained:
        assert (r["dataset"], r["train_dataset"], r["train_preset"]) == ("lab-b@v1", "lab-a@v1", None)
        assert r["dataset_sha256"] == sha["lab-b"] and r["train_dataset_sha256"] == sha["lab-a"]
        assert r["n_test"] > 0 and np.isfinite(r["mse"])
    (zs,) = ResultsFile(results / "persistence" / "results.jsonl").read()
    assert zs["fraction"] == 0.0 and zs["train_dataset"] == "lab-a@v1" and zs["status"] == "ok"
    # validated and planned by the protocol's path: nothing of it is in benchmark/
    assert main(["leaderboard", "validate", str(results), "--protocol", str(proto)]) == 0
    assert "2 valid, 0 with problems" in capsys.readouterr().out
    assert main(["bench", "plan", "--protocol", str(proto), "--model", "lr", "fnn", "--no-timing"]) == 0
    assert "protocol a-to-b: 1 datasets" in capsys.readouterr().out


def test_sample_times_that_differ_are_refused_before_anything_is_written(
    tmp_path: Path, home: Path, capsys: pytest.CaptureFixture
) -> None:
    import_rig(write_rig(tmp_path / "lab-a", n_runs=4, seed=0), "lab-a", "--val-runs", "1", "--test-runs", "1")
    import_rig(write_rig(tmp_path / "fast", n_runs=2, hz=100.0, n=200, seed=9), "lab-fast", "--split-by", "test")
    proto = tmp_path / "a-to-fast.yaml"
    proto.write_text(yaml.safe_dump({**BASE, "name": "a-to-fast", "datasets": [
        {"id": "lab-fast@v1", "train_on": "lab-a@v1"}]}))
    capsys.readouterr()
    results = tmp_path / "results"
    assert main(["bench", "run", "--model", "lr", "--protocol", str(proto), "--results-dir", str(results),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"{proto}: field 'datasets[0].dt_tolerance'" in err and "0.02 s" in err and "0.01 s" in err
    assert "--resample-factor" in err
    assert not results.exists()
