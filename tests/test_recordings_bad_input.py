"""The shared recordings processing on synthetic runs: every bad input is refused or handled as documented."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from dynfm.data.builders import BuildContext, ShardSpec
from dynfm.data.builders.recordings import build_recordings_shard, plan_recordings
from dynfm.data.builders.recordings_process import Processing, process_table
from dynfm.data.builders.recordings_read import RefusedFile, read_run
from dynfm.data.download import ChecksumError
from dynfm.data.trajectory import DataError
from dynfm.fileio import sha256_file

L = 16


def write_run(path: Path, t: np.ndarray, cols: dict[str, np.ndarray], comment: str | None = "# Saving: 0.02 s") -> Path:
    lines = [comment] if comment else []
    lines.append("time," + ",".join(cols))
    for i in range(len(t)):
        lines.append(",".join([repr(float(t[i]))] + [repr(float(c[i])) for c in cols.values()]))
    path.write_text("\n".join(lines) + "\n")
    return path


def good_run(path: Path, n: int = 100, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.02
    return write_run(path, t, {"a": np.sin(t), "b": np.cos(t), "u": rng.uniform(-1, 1, n)})


def cfg_for(folder: Path, **gen) -> dict:
    files = sorted(p for p in folder.iterdir() if p.suffix in (".csv", ".parquet"))
    g = {"time": "time", "states": ["a", "b"], "actions": ["u"], "stride": 8, "root": str(folder),
         "files": [{"path": p.name, "sha256": sha256_file(p)} for p in files]}
    g.update(gen)
    return {"id": "synthetic", "builder": "recordings", "schema": {"L": L, "d_x": 2, "d_u": 1}, "generator": g,
            "splits": {"by": "file", "train": [p.name for p in files]}, "seed": 0}


def build_all(cfg: dict, tmp_path: Path):
    ctx = BuildContext(cache_dir=tmp_path / "cache")
    out = [build_recordings_shard(cfg, s, ctx) for s in plan_recordings(cfg)]
    counts: dict[str, int] = {}
    for d in out:
        for k, v in d.counts.items():
            counts[k] = counts.get(k, 0) + v
    return out, counts


def test_good_runs_give_all_windows(tmp_path: Path) -> None:
    good_run(tmp_path / "r0.csv")
    good_run(tmp_path / "r1.csv", n=60)
    out, counts = build_all(cfg_for(tmp_path), tmp_path)
    expected = (100 - L) // 8 + 1 + (60 - L) // 8 + 1
    assert counts["windows"] == expected == sum(len(d) for d in out)
    assert counts["files_used"] == 2 and counts["refused_files"] == 0
    d = out[0]
    assert set(d.columns["source_file"]) == {"r0.csv", "r1.csv"}
    i = d.columns["source_file"].index("r1.csv") + 2
    start = d.columns["start_index"][i]
    assert start == 16
    raw = read_run(tmp_path / "r1.csv")
    np.testing.assert_allclose(d.x[i, :, 0], raw.columns["a"][start : start + L], rtol=1e-6)
    np.testing.assert_allclose(d.u[i, :, 0], raw.columns["u"][start : start + L], rtol=1e-6)
    np.testing.assert_allclose(d.dt, 0.02, rtol=1e-5)


def test_missing_column_refuses_the_file_and_counts_it(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    good_run(tmp_path / "ok.csv")
    t = np.arange(50) * 0.02
    write_run(tmp_path / "bad.csv", t, {"a": t, "u": t})  # no column b
    with caplog.at_level(logging.WARNING, logger="dynfm.data.recordings"):
        out, counts = build_all(cfg_for(tmp_path), tmp_path)
    assert counts["refused_files"] == 1 and counts["refused_missing_column"] == 1
    assert counts["files_used"] == 1 and set(out[0].columns["source_file"]) == {"ok.csv"}
    assert "bad.csv" in caplog.text and "'b'" in caplog.text
    with pytest.raises(RefusedFile, match=r"bad\.csv: missing column\(s\) \['b'\]"):
        build_all(cfg_for(tmp_path, on_bad_file="error"), tmp_path)


def test_nan_row_breaks_windows_and_names_the_line(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    n = 100
    t = np.arange(n) * 0.02
    a = np.sin(t)
    a[40] = np.nan
    write_run(tmp_path / "nan.csv", t, {"a": a, "b": t, "u": t})
    with caplog.at_level(logging.WARNING, logger="dynfm.data.recordings"):
        out, counts = build_all(cfg_for(tmp_path), tmp_path)
    # data row 40 is file line 43 (comment, header, then 1-based rows)
    assert "nan.csv" in caplog.text and "line 43" in caplog.text
    assert counts["rows_with_nan"] == 1
    starts = out[0].columns["start_index"]
    on_grid = np.arange(0, n - L + 1, 8)
    hit = [s for s in on_grid if s <= 40 < s + L]
    assert counts["windows_refused_nan"] == len(hit) == 2
    assert counts["windows"] == len(on_grid) - len(hit) == len(starts)
    assert all(not (s <= 40 < s + L) for s in starts)
    assert np.all(np.isfinite(out[0].x))


def test_empty_cell_is_a_nan(tmp_path: Path) -> None:
    p = good_run(tmp_path / "r.csv", n=40)
    lines = p.read_text().splitlines()
    cells = lines[10].split(",")
    cells[2] = ""
    lines[10] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    _, counts = build_all(cfg_for(tmp_path), tmp_path)
    assert counts["rows_with_nan"] == 1 and counts["refused_files"] == 0


def test_non_monotonic_time_is_refused_with_file_and_line(tmp_path: Path) -> None:
    t = np.arange(60) * 0.02
    t[30] = t[28]
    write_run(tmp_path / "back.csv", t, {"a": t, "b": t, "u": t})
    _, counts = build_all(cfg_for(tmp_path), tmp_path)
    assert counts["refused_nonmonotonic_time"] == 1 and counts["windows"] == 0
    with pytest.raises(RefusedFile, match=r"back\.csv line 33: time .* does not increase"):
        build_all(cfg_for(tmp_path, on_bad_file="error"), tmp_path)


def test_time_gap_window_is_refused_never_straddled(tmp_path: Path) -> None:
    n = 120
    t = np.arange(n) * 0.02
    t[50:] += 0.03  # one step of 0.05 s between rows 49 and 50
    write_run(tmp_path / "gap.csv", t, {"a": np.sin(t), "b": t, "u": t})
    out, counts = build_all(cfg_for(tmp_path), tmp_path)
    assert counts["time_gaps"] == 1
    on_grid = np.arange(0, n - L + 1, 8)
    straddle = [s for s in on_grid if s <= 49 and s + L - 1 >= 50]
    assert counts["windows_refused_gap"] == len(straddle) > 0
    starts = out[0].columns["start_index"]
    for s in starts:
        steps = np.diff(t[s : s + L])
        assert np.allclose(steps, 0.02)
    assert counts["windows"] == len(on_grid) - len(straddle)


def test_unparseable_line_and_short_file(tmp_path: Path) -> None:
    p = good_run(tmp_path / "text.csv", n=40)
    lines = p.read_text().splitlines()
    lines[7] = lines[7].replace(lines[7].split(",")[1], "abc")
    p.write_text("\n".join(lines) + "\n")
    good_run(tmp_path / "short.csv", n=L - 1)
    _, counts = build_all(cfg_for(tmp_path), tmp_path)
    assert counts["refused_unparseable"] == 1 and counts["refused_too_short"] == 1 and counts["refused_files"] == 2
    with pytest.raises(RefusedFile, match=r"text\.csv line 8: column 'a' value 'abc'"):
        process_table(read_run(p), Processing.from_config(cfg_for(tmp_path)))


def test_changed_file_fails_its_checksum(tmp_path: Path) -> None:
    p = good_run(tmp_path / "r.csv")
    cfg = cfg_for(tmp_path)
    p.write_text(p.read_text().replace("0.0,", "0.5,", 1))
    with pytest.raises(ChecksumError, match="expected sha256"):
        build_all(cfg, tmp_path)


def test_parquet_runs(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = np.arange(64) * 0.01
    pq.write_table(pa.table({"time": t, "a": np.sin(t), "b": np.cos(t), "u": t}), tmp_path / "r.parquet")
    out, counts = build_all(cfg_for(tmp_path), tmp_path)
    assert counts["windows"] == (64 - L) // 8 + 1
    np.testing.assert_allclose(out[0].dt, 0.01, rtol=1e-5)


def test_wrapped_angle_is_continuous_inside_each_window(tmp_path: Path) -> None:
    n = 200
    t = np.arange(n) * 0.02
    angle = np.angle(np.exp(1j * 3.0 * t))  # rotating at 3 rad/s, wrapping at +-pi
    write_run(tmp_path / "spin.csv", t, {"a": angle, "b": t, "u": t})
    out, _ = build_all(cfg_for(tmp_path, unwrap=["a"]), tmp_path)
    x = out[0].x[:, :, 0]
    assert np.all(np.abs(np.diff(x, axis=1)) < 0.1)
    np.testing.assert_allclose(np.diff(x, axis=1), 3.0 * 0.02, atol=1e-5)
    assert np.all((x[:, 0] >= -np.pi) & (x[:, 0] < np.pi))


def test_filtered_difference_and_resampling(tmp_path: Path) -> None:
    """Encoder-quantized 500 Hz angle -> 100 Hz state + velocity; the action is the interval mean."""
    n = 3000
    t = np.arange(n) * 0.002
    step = 2 * np.pi / 2048
    angle = np.round(0.3 * np.sin(2 * np.pi * 1.5 * t) / step) * step
    u = np.where((np.arange(n) // 37) % 2 == 0, 1.0, -1.0)
    write_run(tmp_path / "q.csv", t, {"a": angle, "u": u})
    cfg = cfg_for(tmp_path, states=["a", "a_dot"], derive={"a_dot": {"from": "a"}}, resample={"factor": 5},
                  filter={"cutoff_hz": 25.0}, skip_rows=100, stride=16)
    out, counts = build_all(cfg, tmp_path)
    d = out[0]
    assert counts["windows"] == len(d) > 0
    np.testing.assert_allclose(d.dt, 0.01, rtol=1e-5)
    for i in range(1, len(d) - 1):  # (edge windows see filter start-up)
        s = d.columns["start_index"][i]
        tt = t[s : s + 5 * L : 5]
        np.testing.assert_allclose(d.x[i, :, 0], 0.3 * np.sin(2 * np.pi * 1.5 * tt), atol=2e-3)
        np.testing.assert_allclose(d.x[i, :, 1], 0.3 * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * tt), atol=0.05)
        np.testing.assert_allclose(d.u[i, :, 0], u[s : s + 5 * L].reshape(L, 5).mean(1), atol=1e-6)
    assert d.columns["start_index"][0] == 100


@pytest.mark.parametrize(
    ("gen", "field"),
    [
        ({"time": None}, "generator.time"),
        ({"states": "a"}, "generator.states"),
        ({"derive": {"v": {"from": "a"}}, "filter": {"cutoff_hz": 10.0}}, "generator.derive.v"),
        ({"resample": {"factor": 5}}, "generator.filter.cutoff_hz"),
        ({"gap_tolerance": 2}, "generator.gap_tolerance"),
        ({"on_bad_file": "skip"}, "generator.on_bad_file"),
        ({"colour": 1}, "generator"),
    ],
)
def test_bad_processing_config_names_the_field(tmp_path: Path, gen: dict, field: str) -> None:
    good_run(tmp_path / "r.csv")
    with pytest.raises(DataError, match=field.replace(".", r"\.")):
        Processing.from_config(cfg_for(tmp_path, **gen))


def test_split_by_run_is_a_seeded_permutation(tmp_path: Path) -> None:
    for i in range(10):
        good_run(tmp_path / f"r{i}.csv", n=40, seed=i)
    cfg = cfg_for(tmp_path)
    cfg["splits"] = {"by": "run", "val_runs": 2, "test_runs": 3}
    specs = plan_recordings(cfg)
    runs = {s.split: [f["path"] for f in s.payload["files"]] for s in specs}
    assert [len(runs[k]) for k in ("train", "val", "test")] == [5, 2, 3]
    assert len(set(sum(runs.values(), []))) == 10
    assert plan_recordings(cfg)[0].payload == specs[0].payload  # reproducible
    cfg["seed"] = 1
    assert {s.split: s.payload["files"] for s in plan_recordings(cfg)} != {s.split: s.payload["files"] for s in specs}


def test_a_run_in_two_splits_is_refused(tmp_path: Path) -> None:
    good_run(tmp_path / "r.csv")
    cfg = cfg_for(tmp_path)
    cfg["splits"] = {"by": "file", "train": ["r.csv"], "test": ["r.csv"]}
    with pytest.raises(DataError, match="both"):
        plan_recordings(cfg)


def test_extra_split_counts_are_not_doubled(tmp_path: Path) -> None:
    good_run(tmp_path / "r.csv")
    cfg = cfg_for(tmp_path)
    cfg["splits"] = {"by": "file", "test": ["r.csv"], "extra": {"fewshot-train": ["r.csv"]}}
    specs = plan_recordings(cfg)
    assert [s.split for s in specs] == ["test", "fewshot-train"]
    d = build_recordings_shard(cfg, ShardSpec("fewshot-train", 0, 0, payload=specs[1].payload),
                               BuildContext(cache_dir=tmp_path))
    assert d.counts == {"fewshot_train_windows": len(d)}
