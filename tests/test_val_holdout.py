"""``val_holdout``: a few-shot protocol validates on the held-out end of its training run, not on what it trains on."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.cli import main
from dynfm.data.trajectory import TrajectorySet
from dynfm.harness.protocol import ProtocolError, parse_protocol
from dynfm.harness.protocol_files import load_protocol
from dynfm.harness.run_data import Cell, DataCache
from dynfm.harness.val_holdout import holdout_positions

REPO = Path(__file__).resolve().parents[1]
HOLDOUT = REPO / "benchmark" / "ip02-fewshot-holdout.yaml"

SPY = '''
import json, os
import numpy as np


class Spy:
    """Persistence that writes down which windows (run, start) its fit got as training and validation."""

    name = "spy"
    kind = "from-scratch"

    def fit(self, train, val, *, seed):
        rows = lambda ts: [[str(f), int(s)] for f, s in zip(ts.extra["source_file"], ts.extra["start_index"])]
        with open(os.environ["SPY_OUT"], "a") as f:
            f.write(json.dumps({"train": rows(train), "val": rows(val), "L": int(train.L)}) + "\\n")

    def predict(self, x_ctx, u_ctx, u_future):
        return np.repeat(x_ctx[:, -1:], u_future.shape[1], axis=1)
'''


def _set(starts: list[int], files: list[str], length: int = 8) -> TrajectorySet:
    n = len(starts)
    ts = TrajectorySet.from_arrays(np.zeros((n, length, 1), np.float32), np.zeros((n, length, 1), np.float32), 0.1)
    ts.extra = {"start_index": np.asarray(starts), "source_file": np.asarray(files, dtype=object)}
    return ts


def test_each_run_is_cut_in_time_and_the_straddling_windows_dropped() -> None:
    """Two runs, rows out of order, stride 2 and L 8: the last quarter of each run validates, and a
    training window is kept only if it ends before the first held-out window starts."""
    starts = [14, 0, 2, 4, 6, 8, 10, 12] + [0, 2, 4, 6, 8, 10, 12, 14]
    ts = _set(starts, ["a"] * 8 + ["b"] * 8)
    train, val = holdout_positions(ts, 0.25, "here")
    s = ts.extra["start_index"]
    assert [int(s[p]) for p in val] == [12, 14, 12, 14]  # the last 2 of 8 in time, per run (a's 14 is row 0)
    assert [int(s[p]) for p in train] == [0, 2, 4, 0, 2, 4]  # 6, 8, 10 overlap [12, 22): dropped
    files = ts.extra["source_file"]
    for t in train:
        for v in val:
            if files[t] == files[v]:
                assert int(s[t]) + ts.L <= int(s[v])  # no shared sample
    with pytest.raises(ProtocolError, match="run a has 8 windows.*leaves no training window"):
        holdout_positions(_set(starts[:8], ["a"] * 8), 0.7, "here")
    with pytest.raises(ProtocolError, match="here: field 'val_holdout' needs .*no 'source_file'"):
        holdout_positions(TrajectorySet.from_arrays(np.zeros((4, 8, 1)), np.zeros((4, 8, 1)), 0.1), 0.25, "here")


def _entry(**over: object) -> dict:
    raw = yaml.safe_load(HOLDOUT.read_text())
    raw["datasets"][0].update(over)
    return raw


@pytest.mark.parametrize(
    ("over", "field", "msg"),
    [
        ({"val_holdout": {"last_fraction": 1.0}}, "datasets[0].val_holdout.last_fraction", "must lie in (0, 1)"),
        ({"val_holdout": {"first_fraction": 0.2}}, "datasets[0].val_holdout", "must be a mapping"),
        ({"val_holdout": 0.25}, "datasets[0].val_holdout", "must be a mapping"),
        (
            {"splits": {"train": "fewshot-train", "val": "fewshot-train", "test": "fewshot-test"}},
            "datasets[0].splits.val",
            "drop splits.val",
        ),
        ({"splits": None, "fractions": [0.02, 1.0]}, "datasets[0].fractions", "fractions must be [1.0] or []"),
    ],
)
def test_errors_name_the_field(over: dict, field: str, msg: str) -> None:
    with pytest.raises(ProtocolError) as e:
        parse_protocol(_entry(**over), "p.yaml")
    assert f"p.yaml: field '{field}'" in str(e.value) and msg in str(e.value)


def test_the_field_is_hashed_only_where_set() -> None:
    """ip02-fewshot-holdout is ip02-fewshot-steps but for the validation: the hashes differ, and
    without the field a protocol hashes as before (the published hashes are in committed records)."""
    holdout, steps = load_protocol(HOLDOUT), load_protocol(REPO / "benchmark" / "ip02-fewshot-steps.yaml")
    assert holdout.datasets[0].val_holdout == 0.25 and steps.datasets[0].val_holdout is None
    assert holdout.budgets == steps.budgets and holdout.sha256 != steps.sha256
    raw = yaml.safe_load((REPO / "benchmark" / "ip02-fewshot-steps.yaml").read_text())
    assert parse_protocol(raw, "x").sha256 == steps.sha256
    del raw["datasets"][0]["splits"]["val"]
    raw["datasets"][0]["val_holdout"] = {"last_fraction": 0.25}
    raw["name"] = "ip02-fewshot-holdout"
    assert parse_protocol(raw, "x").sha256 == holdout.sha256  # only name and validation differ
    recorded = {json.loads(x)["protocol_sha256"] for x in (REPO / "leaderboard/results/lr/results.jsonl").open()
                if '"ip02-fewshot-steps"' in x}
    assert recorded == {steps.sha256}


def test_held_out_windows_never_reach_the_fit_and_the_protocol_validates(
    tmp_path: Path, mirror_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """On the real IP02 recordings, through `dynfm bench run`: every fit's training windows share no
    sample with its validation windows, which are the training run's last 25 %; lr's records validate."""
    import dynfm

    proto = load_protocol(HOLDOUT)
    d = proto.datasets[0]
    run = dynfm.load_dataset(d.id, "fewshot-train", progress=False)
    data = DataCache(progress=False).run_data(proto, Cell(d, 1.0, 0, 0), zero_shot=False)
    assert not set(data.train.ids) & set(data.val.ids) and set(data.train.ids) | set(data.val.ids) < set(run.ids)
    assert data.val.meta["split"] == "fewshot-train[holdout]"
    # docs/protocols.md states the cut's counts: they are the data's
    said = re.search(
        r"of the training run's (\d+) windows, the last (\d+) validate, the first\s+(\d+) train and the (\d+) between",
        (REPO / "docs" / "protocols.md").read_text(),
    )
    assert said, "docs/protocols.md: the sentence with the counts of ip02-fewshot-holdout's cut is gone"
    n, n_val, n_train = len(run), len(data.val), len(data.train)
    assert [int(g) for g in said.groups()] == [n, n_val, n_train, n - n_val - n_train]

    (tmp_path / "spy.py").write_text(SPY)
    monkeypatch.setenv("SPY_OUT", str(tmp_path / "spy.jsonl"))
    results = tmp_path / "results"
    for model in (f"{tmp_path / 'spy.py'}:Spy", "lr"):
        rc = main(["bench", "run", "--model", model, "--protocol", str(HOLDOUT), "--results-dir", str(results),
                   "--no-progress", "--threads", "1"])
        assert rc == 0, capsys.readouterr()
    fits = [json.loads(x) for x in (tmp_path / "spy.jsonl").read_text().splitlines()]
    assert len(fits) == proto.repeats and all(f == fits[0] for f in fits)  # every repeat: the same cut
    seen = fits[0]
    starts = sorted(int(s) for s in run.extra["start_index"])
    k = int(np.ceil(0.25 * len(starts)))
    assert sorted(s for _, s in seen["val"]) == starts[-k:]
    assert seen["train"] and all(s + seen["L"] <= starts[-k] for _, s in seen["train"])
    assert {f for f, _ in seen["train"] + seen["val"]} == set(run.extra["source_file"])
    lr = [json.loads(x) for x in (results / "lr" / "results.jsonl").read_text().splitlines()]
    assert len(lr) == proto.repeats and all(r["status"] == "ok" and r["protocol_sha256"] == proto.sha256 for r in lr)
    assert main(["leaderboard", "validate", str(results / "lr")]) == 0
