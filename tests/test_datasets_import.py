"""``dynfm datasets import``: a folder of runs + a column map → a versioned, checksummed dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.cli import main


def write_runs(folder: Path, n_runs: int = 8, n: int = 120) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for r in range(n_runs):
        rng = np.random.default_rng(r)
        t = np.arange(n) * 0.01
        pos = np.cumsum(rng.normal(0, 0.01, n))
        ang = np.sin(t * (1 + r))
        u = rng.uniform(-1, 1, n)
        lines = ["stamp,pos,ang,volt,comment_free"]
        lines += [f"{float(t[i])!r},{float(pos[i])!r},{float(ang[i])!r},{float(u[i])!r},0" for i in range(n)]
        (folder / f"run{r:02d}.csv").write_text("\n".join(lines) + "\n")


def do_import(folder: Path, defs: Path, *extra: str) -> int:
    return main(["datasets", "import", str(folder), "--id", "my-rig", "--into", str(defs), "--time", "stamp",
                 "--states", "pos,ang,ang_dot", "--derive", "ang_dot=ang", "--cutoff-hz", "20", "--actions", "volt",
                 "--L", "32", "--stride", "16", "--quiet", *extra])


def test_import_builds_a_split_by_run_dataset(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture) -> None:
    folder, defs = tmp_path / "runs", tmp_path / "defs"
    write_runs(folder)
    assert do_import(folder, defs) == 0
    cfg = yaml.safe_load((defs / "my-rig" / "config.yaml").read_text())
    assert cfg["version"] == "v1" and cfg["builder"] == "recordings"
    assert len(cfg["generator"]["files"]) == 8 and all(len(f["sha256"]) == 64 for f in cfg["generator"]["files"])
    assert (defs / "my-rig" / "README.md").read_text().startswith("---\n")
    assert (defs / "my-rig" / "v1" / "manifest.json").exists()
    out = capsys.readouterr().out
    assert "built my-rig@v1" in out

    monkeypatch.setenv("DYNFM_DATASETS", str(defs))
    from dynfm.data.api import load_dataset

    sets = {s: load_dataset("my-rig@v1", split=s, progress=False) for s in ("train", "val", "test")}
    runs = {s: set(ts.extra["source_file"].tolist()) for s, ts in sets.items()}
    assert sum(len(v) for v in runs.values()) == 8
    assert not (runs["train"] & runs["val"] or runs["train"] & runs["test"] or runs["val"] & runs["test"])
    ts = sets["train"]
    assert ts.x.shape[1:] == (32, 3) and ts.u.shape[1:] == (32, 1)
    per_run = (120 - 32) // 16 + 1
    assert len(ts) == per_run * len(runs["train"])
    # the derived velocity follows d/dt sin((1 + r) t)
    i = 1
    r = int(ts.extra["source_file"][i][3:5])
    s = int(ts.extra["start_index"][i])
    tt = (s + np.arange(32)) * 0.01
    np.testing.assert_allclose(ts.x[i, 4:-4, 2], (1 + r) * np.cos((1 + r) * tt[4:-4]), atol=0.05 * (1 + r))


def test_reimport_is_stable_and_a_change_is_a_new_version(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture) -> None:
    folder, defs = tmp_path / "runs", tmp_path / "defs"
    write_runs(folder, n_runs=4)
    assert do_import(folder, defs, "--no-build") == 0
    first = (defs / "my-rig" / "config.yaml").read_text()
    assert do_import(folder, defs, "--no-build") == 0
    assert "unchanged" in capsys.readouterr().out
    assert (defs / "my-rig" / "config.yaml").read_text() == first
    assert do_import(folder, defs) == 0  # build v1 and publish its manifest
    # a recording changes after import: the build refuses it, with both hashes
    p = folder / "run01.csv"
    original = p.read_text()
    p.write_text(original.replace(",0\n", ",1\n", 1))
    monkeypatch.setenv("DYNFM_DATASETS", str(defs))
    from dynfm.data.build import build_dataset
    from dynfm.data.download import ChecksumError

    with pytest.raises(ChecksumError, match="expected sha256"):
        build_dataset("my-rig@v1", force=True, progress=False)
    # re-importing the changed folder is refused, naming the file, v1 and --new-version; nothing is written
    capsys.readouterr()
    assert do_import(folder, defs, "--no-build") == 2
    err = capsys.readouterr().err
    assert "my-rig@v1 is already defined" in err and "run01.csv" in err and "--new-version" in err
    assert "my-rig@v2" in err
    assert yaml.safe_load((defs / "my-rig" / "config.yaml").read_text())["version"] == "v1"
    # asked for, it is a new version, said so; v1 stays resolvable from its manifest
    assert do_import(folder, defs, "--no-build", "--new-version") == 0
    assert "my-rig@v2 is a new version" in capsys.readouterr().out
    cfg = yaml.safe_load((defs / "my-rig" / "config.yaml").read_text())
    assert cfg["version"] == "v2"
    from dynfm.data.registry import resolve

    old = resolve("my-rig@v1")
    assert old.version == "v1"
    assert {f["sha256"] for f in old.config["generator"]["files"]} != {f["sha256"] for f in cfg["generator"]["files"]}


def test_reimport_with_another_option_names_the_option_and_keeps_v1(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture) -> None:
    folder, defs = tmp_path / "runs", tmp_path / "defs"
    write_runs(folder, n_runs=4)
    assert do_import(folder, defs, "--no-build") == 0
    first = (defs / "my-rig" / "config.yaml").read_text()
    capsys.readouterr()
    assert do_import(folder, defs, "--no-build", "--stride", "8") == 2
    err = capsys.readouterr().err
    assert "generator.stride: 16 -> 8" in err and "my-rig@v1" in err and "--new-version" in err
    assert (defs / "my-rig" / "config.yaml").read_text() == first  # nothing written
    assert do_import(folder, defs, "--no-build") == 0 and "unchanged" in capsys.readouterr().out


def test_column_map_naming_a_missing_column_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    folder, defs = tmp_path / "runs", tmp_path / "defs"
    write_runs(folder, n_runs=3)
    rc = main(["datasets", "import", str(folder), "--id", "my-rig", "--into", str(defs), "--time", "stamp",
               "--states", "pos,angle", "--actions", "volt", "--no-build"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "run00.csv" in err and "'angle'" in err and "3 of 3" in err
    assert not (defs / "my-rig").exists()  # nothing written


def test_column_map_file_and_parquet_runs(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder, defs = tmp_path / "runs", tmp_path / "defs"
    folder.mkdir()
    for r in range(3):
        t = np.arange(80) * 0.02
        pq.write_table(pa.table({"t": t, "q": np.sin(t + r), "f": np.cos(t)}), folder / f"r{r}.parquet")
    (tmp_path / "map.yaml").write_text("time: t\nstates: [q]\nactions: [f]\nstate_units: [rad]\naction_units: [N]\n")
    rc = main(["datasets", "import", str(folder), "--id", "pq-rig", "--into", str(defs), "--map",
               str(tmp_path / "map.yaml"), "--L", "16", "--quiet", "--val-runs", "1", "--test-runs", "1"])
    assert rc == 0
    cfg = yaml.safe_load((defs / "pq-rig" / "config.yaml").read_text())
    assert cfg["schema"]["state_units"] == ["rad"] and cfg["splits"] == {"by": "run", "val_runs": 1, "test_runs": 1}


def test_bad_id_and_empty_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "empty").mkdir()
    assert main(["datasets", "import", str(tmp_path / "empty"), "--id", "Bad_Id", "--time", "t", "--states", "a"]) == 2
    assert "--id" in capsys.readouterr().err
    assert main(["datasets", "import", str(tmp_path / "empty"), "--id", "ok", "--time", "t", "--states", "a"]) == 2
    assert "no .csv or .parquet" in capsys.readouterr().err
