"""Parquet and HDF5 round trips, manifest checks, the registry, and the bad inputs of the data layer."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml

import dynfm
from dynfm.data import cache, parquet
from dynfm.data.build import build_dataset, fraction_subsets
from dynfm.data.hdf5 import export_hdf5, read_hdf5
from dynfm.data.manifest import Manifest
from dynfm.data.registry import resolve
from dynfm.data.trajectory import DataError, TrajectorySet
from dynfm.fileio import sha256_file

SPEC = "rkhs-pretrain"


@pytest.fixture(scope="module")
def small() -> Manifest:
    return build_dataset(SPEC, preset="small", progress=False)


def test_parquet_layout_is_flat_fixed_size_zstd(small: Manifest) -> None:
    entry = small.files_of("train")[0]
    path = small.folder / entry["path"]
    schema = pq.read_schema(path)
    L, d_x, d_u = 64, 4, 1
    for name, width in (("x", L * d_x), ("u", L * d_u)):
        t = schema.field(name).type
        assert pa.types.is_fixed_size_list(t) and t.list_size == width and t.value_type == pa.float32()
    assert schema.field("traj_id").type == pa.int64() and schema.field("dt").type == pa.float32()
    for name in ("params", "f_support", "f_alpha", "d_x"):
        assert name in schema.names
    meta = json.loads(schema.metadata[b"dynfm"])
    assert (meta["L"], meta["d_x"], meta["d_u"]) == (L, d_x, d_u)
    col = pq.ParquetFile(path).metadata.row_group(0)
    enc = {col.column(i).path_in_schema: col.column(i) for i in range(col.num_columns)}
    xcol = next(v for k, v in enc.items() if k.startswith("x."))
    assert xcol.compression == "ZSTD"
    assert "BYTE_STREAM_SPLIT" in xcol.encodings


def test_parquet_round_trip_exact(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    x = rng.standard_normal((7, 5, 3)).astype(np.float32)
    u = rng.standard_normal((7, 5, 2)).astype(np.float32)
    params = [json.dumps({"i": i}) for i in range(7)]
    table = parquet.build_table(np.arange(7) + 100, x, u, np.full(7, 0.1, np.float32), params,
                                {"source_file": [f"run{i % 2}.csv" for i in range(7)], "start_index": np.arange(7)})
    parquet.write_table(tmp_path / "t.parquet", table)
    back = parquet.read_columns(tmp_path / "t.parquet")
    assert np.array_equal(back["x"], x) and np.array_equal(back["u"], u)
    assert back["traj_id"].tolist() == list(range(100, 107)) and back["params"] == params
    assert back["source_file"][1] == "run1.csv" and back["start_index"].tolist() == list(range(7))
    assert not list(tmp_path.glob(".*tmp")), "no temp file may be left behind"


def test_load_dataset_returns_verified_split(small: Manifest) -> None:
    ts = dynfm.load_dataset(SPEC, split="val", preset="small")
    assert isinstance(ts, TrajectorySet) and len(ts) == 500 and ts.x.shape == (500, 64, 4)
    assert ts.ids.tolist() == small.split_ids("val")
    assert ts.meta["dataset"] == "rkhs-pretrain@v1" and ts.meta["manifest_sha256"] == small.sha256
    assert set(ts.stats) == {"x_mean", "x_std", "u_mean", "u_std"}
    torch_view = ts.to_torch()
    assert torch_view["x"].shape == (500, 64, 4) and torch_view["x"].data_ptr() == ts.x.__array_interface__["data"][0]
    # the ids of the three splits are disjoint and cover every row once
    ids = [set(small.split_ids(s)) for s in ("train", "val", "test")]
    assert not (ids[0] & ids[1]) and not (ids[0] & ids[2]) and not (ids[1] & ids[2])


def test_hdf5_export_reads_back_with_plain_h5py(small: Manifest, tmp_path: Path) -> None:
    out = export_hdf5(small, tmp_path / "e.h5")
    ts = dynfm.load_dataset(SPEC, split="train", preset="small")
    with h5py.File(out, "r") as h5:
        assert h5["x"].shape == (5000, 64, 4) and h5["x"].chunks[0] <= 256
        assert h5["x"].compression == "gzip" and h5["x"].shuffle
        assert np.array_equal(h5["x"][:4000], ts.x)
        assert json.loads(h5.attrs["manifest"])["dataset_id"] == "rkhs-pretrain"
    back = read_hdf5(out)
    assert back["split"][:1] == ["train"] and back["params"][0] == ts.params[0]


def test_hugging_face_datasets_loads_the_folder_offline(small: Manifest, monkeypatch: pytest.MonkeyPatch) -> None:
    datasets = pytest.importorskip("datasets")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HOME", str(small.folder.parent / "hf"))
    ds = datasets.load_dataset("parquet", data_dir=str(small.folder / "data"))
    assert ds["train"].num_rows == 4000 and ds["test"].num_rows == 500
    row = ds["validation"][0] if "validation" in ds else ds["val"][0]
    assert len(row["x"]) == 64 * 4
    # the built folder carries the card, so it loads as a dataset of its own with named splits
    by_card = datasets.load_dataset(str(small.folder))
    assert by_card["train"].num_rows == 4000 and by_card["validation"].num_rows == 500
    # dynfm's view in Hugging Face form is the files' own: same columns, dtypes, shapes, rows, split name
    val = dynfm.load_dataset(SPEC, split="val", preset="small")
    hf = val.to_hf()
    assert hf.features == by_card["validation"].features
    assert hf.features["x"] == datasets.List(datasets.Value("float32"), length=64 * 4)  # flat float32, row-major
    assert hf.split == "validation" and hf.num_rows == by_card["validation"].num_rows
    assert hf[7] == by_card["validation"][7] and list(hf.column_names) == list(by_card["validation"].column_names)
    assert np.array_equal(np.asarray(hf[7]["x"], dtype=np.float32).reshape(64, 4), val.x[7])


def test_one_split_name_mapping_on_both_routes() -> None:
    """dynfm's ``val`` is Hugging Face's ``validation``: every committed card maps it the same way
    (the files keep their published names), the importer writes it, and load_dataset takes either name."""
    from dynfm.data.importer import card_text
    from dynfm.data.trajectory import HF_SPLITS, dynfm_split, hf_data_files

    assert HF_SPLITS["val"] == "validation" and dynfm_split("validation") == "val" and dynfm_split("test") == "test"
    want = [{"config_name": "default", "data_files": hf_data_files()}]
    cards = sorted((Path(__file__).resolve().parents[1] / "datasets").glob("*/README.md"))
    assert len(cards) >= 8
    for card in cards:  # each file group names its split as Hugging Face does (a preset's files: prefix-split)
        for config in yaml.safe_load(card.read_text().split("---", 2)[1])["configs"]:
            for files in config["data_files"]:
                ours = re.fullmatch(r"data/(?:[\w.]+-)?(train|val|test)-\*\.parquet", files["path"])
                assert ours and files["split"] == HF_SPLITS[ours[1]], f"{card}: configs {config['config_name']}"
    cfg = {"id": "mine", "title": "Mine", "schema": {"L": 8}, "splits": "by run",
           "generator": {"root": "r", "states": ["a"], "actions": [], "time": "t", "stride": 1, "gap_tolerance": 0.1}}
    assert yaml.safe_load(card_text(cfg, 1).split("---", 2)[1])["configs"] == want


def test_load_dataset_takes_the_hugging_face_split_name(small: Manifest) -> None:
    ts = dynfm.load_dataset(SPEC, split="validation", preset="small")
    assert ts.meta["split"] == "val" and ts.ids.tolist() == small.split_ids("val")


def test_split_ids_compact_ranges_round_trip() -> None:
    from dynfm.data.manifest import compact_ids, expand_ids

    assert compact_ids(list(range(10, 5000))) == {"ranges": [[10, 5000]]}
    scattered = [1, 5, 9, 12]
    assert compact_ids(scattered) == scattered
    ids = list(range(0, 100)) + list(range(200, 300))
    assert expand_ids(compact_ids(ids), "x") == ids
    with pytest.raises(DataError, match="splits.train"):
        expand_ids({"ranges": [[5, 1]]}, "m.json: splits.train")


def test_same_seed_same_sha256(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, small: Manifest) -> None:
    monkeypatch.setenv("DYNFM_HOME", str(tmp_path / "other"))
    again = build_dataset(SPEC, preset="small", progress=False)
    assert again.sha256 == small.sha256
    assert [f["sha256"] for f in again.data["files"]] == [f["sha256"] for f in small.data["files"]]


def test_fraction_subsets_reproducible_and_inside_pool() -> None:
    pool = list(range(1000, 3000))
    a = fraction_subsets(pool, [0.02, 0.1, 1.0], 5, seed=3)
    b = fraction_subsets(pool, [0.02, 0.1, 1.0], 5, seed=3)
    assert a == b and a["1.0"] == "train"
    assert len(a["0.02"]) == 5 and all(len(s) == 40 for s in a["0.02"])
    assert all(set(s) <= set(pool) for s in a["0.1"]) and a["0.1"][0] != a["0.1"][1]
    # adding repeats never changes the existing ones
    assert fraction_subsets(pool, [0.1], 8, seed=3)["0.1"][:5] == a["0.1"]


# ---------------------------------------------------------------------------------------- bad input
def _copy_built(small: Manifest, tmp_path: Path) -> Manifest:
    dst = tmp_path / "copy"
    shutil.copytree(small.folder, dst)
    return Manifest.load(dst / "manifest.json")


def test_corrupted_file_is_refused_and_never_loaded(small: Manifest, tmp_path: Path) -> None:
    m = _copy_built(small, tmp_path)
    entry = m.files_of("train")[0]
    path = m.folder / entry["path"]
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DataError, match=r"sha256 .* differs from the manifest"):
        m.verify_file(entry)
    assert any("sha256" in p for p in m.verify())


def test_truncated_file_is_refused(small: Manifest, tmp_path: Path) -> None:
    m = _copy_built(small, tmp_path)
    entry = m.files_of("test")[0]
    path = m.folder / entry["path"]
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(DataError, match="truncated"):
        m.verify_file(entry)
    with pytest.raises(DataError, match="Parquet"):
        parquet.read_columns(path)


def test_manifest_path_leaving_the_folder_is_refused(small: Manifest, tmp_path: Path) -> None:
    m = _copy_built(small, tmp_path)
    for bad in ("../../etc/passwd", "/etc/passwd", "data/../../x.parquet"):
        m.data["files"][0]["path"] = bad
        m.save(m.folder / "manifest.json")
        with pytest.raises(DataError, match="leaves the dataset folder"):
            Manifest.load(m.folder / "manifest.json")


def test_unknown_dataset_and_version_are_refused() -> None:
    with pytest.raises(KeyError, match="unknown dataset 'no-such-set'"):
        resolve("no-such-set")
    with pytest.raises(KeyError, match="unknown version 'v9'"):
        resolve("rkhs-pretrain@v9")
    with pytest.raises(KeyError, match="invalid dataset id"):
        resolve("Bad Name!")
    with pytest.raises(KeyError, match="unknown preset"):
        dynfm.load_dataset("rkhs-pretrain", preset="huge")


def test_bad_config_in_a_definition_names_file_and_field(definitions: Path) -> None:
    path = definitions / "rkhs-pretrain" / "config.yaml"
    cfg = yaml.safe_load(path.read_text())
    cfg["generator"]["norm_min"], cfg["generator"]["norm_max"] = 5.0, 1.0
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(DataError, match=r"rkhs-pretrain/config.yaml: generator.norm_min"):
        build_dataset("rkhs-pretrain", preset="small", progress=False, force=True)
    path.write_text("id: [unclosed")
    with pytest.raises(DataError, match="invalid YAML"):
        resolve("rkhs-pretrain")


def test_cli_verify_reports_a_tampered_file(small: Manifest, capsys: pytest.CaptureFixture) -> None:
    from dynfm.cli import main

    assert main(["datasets", "verify", SPEC, "--preset", "small"]) == 0
    entry = small.files_of("val")[0]
    path = small.folder / entry["path"]
    original = path.read_bytes()
    try:
        path.write_bytes(original[:-10] + b"0123456789")
        assert main(["datasets", "verify", SPEC, "--preset", "small"]) == 1
        assert "differs from the manifest" in capsys.readouterr().out
    finally:
        path.write_bytes(original)
    assert sha256_file(path) == entry["sha256"]
    assert cache.dataset_dir("rkhs-pretrain", "v1", "small") == small.folder


def test_truncated_hdf5_export_is_refused(small: Manifest, tmp_path: Path) -> None:
    out = export_hdf5(small, tmp_path / "e.h5", splits=["val"])
    out.write_bytes(out.read_bytes()[:4096])
    with pytest.raises(DataError, match="corrupt or truncated HDF5"):
        read_hdf5(out)
    (tmp_path / "other.h5").write_bytes(b"")
    with h5py.File(tmp_path / "plain.h5", "w") as h5:
        h5["x"] = np.zeros(3)
    with pytest.raises(DataError, match="not a dynfm export"):
        read_hdf5(tmp_path / "plain.h5")


def test_no_nan_or_inf_is_ever_written() -> None:
    from dynfm.data.builders import ShardData, ShardSpec
    from dynfm.data.shards import check_shard

    cfg = {"schema": {"L": 3, "d_x": 2, "d_u": 1}}
    x = np.zeros((2, 3, 2), np.float32)
    x[1, 2, 0] = np.nan
    bad = ShardData(x=x, u=np.zeros((2, 3, 1), np.float32), dt=np.ones(2, np.float32), params=["{}", "{}"])
    with pytest.raises(DataError, match="NaN or inf"):
        check_shard(bad, cfg, ShardSpec("train", 0, 0))
    with pytest.raises(DataError, match="finite"):
        TrajectorySet.from_arrays(x)
