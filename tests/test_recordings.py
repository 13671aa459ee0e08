"""The three real-rig builders on the upstream mirror: processing, splits by run, counts in the cards.

Small subsets where possible (a few files per split); the card-count checks process every run of
a dataset because that is what they check (a few seconds on one core).
"""

from __future__ import annotations

import copy
import functools
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.data.builders import BuildContext, get_builder
from dynfm.data.builders.recordings_read import read_run
from dynfm.data.registry import card_header, deep_merge

REPO = Path(__file__).resolve().parents[1]
RECORDED = ("furuta-qube-hw", "cartpole-hw", "cartpole-ip02-hw")


@functools.cache
def _raw_cfg(name: str) -> dict:
    return yaml.safe_load((REPO / "datasets" / name / "config.yaml").read_text())


def load_cfg(name: str, **over) -> dict:
    cfg = copy.deepcopy(_raw_cfg(name))
    cfg.pop("presets", None)
    return deep_merge(cfg, over)


@pytest.fixture
def ctx(mirror_dir: Path, tmp_path: Path) -> BuildContext:
    return BuildContext(cache_dir=tmp_path, mirror=mirror_dir, offline=True)


def build(cfg: dict, ctx: BuildContext) -> dict[str, list]:
    b = get_builder(cfg["builder"])
    return {s.key: (s, b.build_shard(cfg, s, ctx)) for s in b.plan(cfg, ctx)}


def upstream_path(cfg: dict, rel: str, ctx: BuildContext) -> Path:
    entry = next(e for e in cfg["upstream"] if e["path"] == rel)
    return ctx.fetch(entry["url"], entry["sha256"])


@pytest.mark.parametrize("name", RECORDED)
def test_upstream_list_is_complete_and_verified(name: str, mirror_dir: Path) -> None:
    """Every upstream entry exists in the mirror with its sha256, and every mirror run is listed."""
    from dynfm.data.download import url_to_relpath
    from dynfm.fileio import sha256_file

    cfg = load_cfg(name)
    entries = cfg["upstream"]
    folders = {url_to_relpath(e["url"]).parent.parent if "/" in e["path"] else url_to_relpath(e["url"]).parent
               for e in entries}
    assert len(folders) == 1
    root = mirror_dir / folders.pop()
    on_disk = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.csv"))
    assert sorted(e["path"] for e in entries) == on_disk
    for e in entries[:: max(1, len(entries) // 25)]:  # a sample: hashing all 2,570 is the build's job
        assert e["url"].startswith("https://raw.githubusercontent.com/")
        assert sha256_file(mirror_dir / url_to_relpath(e["url"])) == e["sha256"]


def test_furuta_processing(ctx: BuildContext) -> None:
    cfg = load_cfg("furuta-qube-hw", max_runs_per_split=1)
    shards = build(cfg, ctx)
    spec, d = shards["train-00000"]
    assert d.x.shape[1:] == (64, 4) and len(d) == 58  # 9,500 rows -> 1,900 at 100 Hz -> 58 windows
    np.testing.assert_allclose(d.dt, 0.01, rtol=1e-6)
    src = d.columns["source_file"][0]
    raw = read_run(upstream_path(cfg, src, ctx))
    starts = d.columns["start_index"]
    assert starts[0] == 500 and np.all(np.diff(starts) == 160)
    for i in (3, 30):
        s = starts[i]
        # action: mean applied voltage over each 10 ms interval
        np.testing.assert_allclose(d.u[i, :, 0], raw.columns["plant_input"][s : s + 320].reshape(64, 5).mean(1),
                                   atol=1e-5)
        # angles: low-passed encoder readings, within a few encoder steps of the raw samples
        np.testing.assert_allclose(d.x[i, :, 0], raw.columns["theta"][s : s + 320 : 5], atol=4 * 2 * np.pi / 2048)
        # velocities: consistent with the 100 Hz angles (central difference of the state itself)
        for k, kd in ((0, 2), (1, 3)):
            fd = (d.x[i, 2:, k] - d.x[i, :-2, k]) / 0.02
            err = np.abs(fd - d.x[i, 1:-1, kd])
            assert np.median(err) < 0.05 * (np.abs(d.x[i, :, kd]).max() + 0.1)
    p = json.loads(d.params[0])
    assert p["kind"] == "recording" and p["nominal"]["Rm"] == 8.4 and p["source_file"] == src


def test_furuta_split_by_run() -> None:
    cfg = load_cfg("furuta-qube-hw")
    specs = get_builder("furuta-qube").plan(cfg, BuildContext(cache_dir=Path(".")))
    runs: dict[str, set[str]] = {}
    for s in specs:
        runs.setdefault(s.split, set()).update(f["path"] for f in s.payload["files"])
    assert {k: len(v) for k, v in runs.items()} == {"train": 35, "val": 5, "test": 8}
    assert not (runs["train"] & runs["val"] or runs["train"] & runs["test"] or runs["val"] & runs["test"])


def test_cartpole_hw_processing_and_upstream_split(ctx: BuildContext) -> None:
    cfg = load_cfg("cartpole-hw")
    b = get_builder("cartpole-hw")
    specs = b.plan(cfg, ctx)
    runs: dict[str, set[str]] = {}
    for s in specs:
        runs.setdefault(s.split, set()).update(f["path"] for f in s.payload["files"])
    assert {k: len(v) for k, v in runs.items()} == {"train": 2500, "val": 20, "test": 50}
    assert all(p.startswith({"train": "Train/", "val": "Validate/", "test": "Test/"}[k]) for k, v in runs.items()
               for p in v)
    small = load_cfg("cartpole-hw", max_runs_per_split=4)
    for _, (_, d) in build(small, ctx).items():
        theta = d.x[:, :, 2]
        assert np.all(np.abs(np.diff(theta, axis=1)) < np.pi)  # unwrapped inside each window
        assert np.all((theta[:, 0] >= -np.pi) & (theta[:, 0] < np.pi))
        for i in range(0, len(d), 7):
            raw = read_run(upstream_path(small, d.columns["source_file"][i], ctx))
            s = d.columns["start_index"][i]
            t = raw.columns["time"][s : s + 64]
            steps = np.diff(t)
            assert np.all(np.abs(steps / np.median(np.diff(raw.columns["time"])) - 1) <= 0.5)
            np.testing.assert_allclose(d.dt[i], steps.mean(), rtol=1e-5)
            # logged velocities and action, untouched; angle equal up to a multiple of 2 pi
            np.testing.assert_allclose(d.x[i, :, 3], raw.columns["angleD"][s : s + 64], rtol=1e-6)
            np.testing.assert_allclose(d.x[i, :, 1], raw.columns["positionD"][s : s + 64], rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(d.u[i, :, 0], raw.columns["Q"][s : s + 64], rtol=1e-6)
            dtheta = d.x[i, :, 2] - raw.columns["angle"][s : s + 64]
            np.testing.assert_allclose(np.round(dtheta / (2 * np.pi)) * 2 * np.pi, dtheta, atol=1e-5)


def test_ip02_test_only_with_fewshot_splits(ctx: BuildContext) -> None:
    cfg = load_cfg("cartpole-ip02-hw")
    shards = build(cfg, ctx)
    by_split: dict[str, list] = {}
    for spec, d in shards.values():
        by_split.setdefault(spec.split, []).append(d)
    assert set(by_split) == {"test", "fewshot-train", "fewshot-test"}

    def key(ds: list) -> set:
        cols = [(d.columns["source_file"], d.columns["start_index"]) for d in ds]
        return {(s, int(i)) for src, start in cols for s, i in zip(src, start, strict=True)}

    test, ftrain, ftest = key(by_split["test"]), key(by_split["fewshot-train"]), key(by_split["fewshot-test"])
    assert {s for s, _ in ftrain} == {"167332rtc.csv"}
    assert not ({s for s, _ in ftrain} & {s for s, _ in ftest})
    assert ftrain | ftest == test  # the few-shot splits partition the test windows by run
    # the same window has the same numbers in both places
    t = {(s, int(i)): x for d in by_split["test"] for s, i, x in zip(d.columns["source_file"],
                                                                     d.columns["start_index"], d.x, strict=True)}
    d = by_split["fewshot-train"][0]
    np.testing.assert_array_equal(d.x[3], t[(d.columns["source_file"][3], int(d.columns["start_index"][3]))])
    np.testing.assert_allclose(d.x[0, 0], [0.0, 0.0, np.pi, 0.0], atol=1e-6)  # starts hanging, at rest


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cartpole-fixed-zero", "cartpole-random-pink", *RECORDED])
def test_card_counts_match_the_data(name: str, mirror_dir: Path, tmp_path: Path) -> None:
    """The rows per split stated in each card's header equal what the builder produces."""
    rows = card_header(REPO / "datasets" / name / "README.md")["dynfm"]["rows"]
    cfg = load_cfg(name)
    b = get_builder(cfg["builder"])
    ctx = BuildContext(cache_dir=tmp_path, mirror=mirror_dir, offline=True)
    got: dict[str, int] = {}
    if cfg["source"] == "generated":  # rows are what plan() promises; build_shard honours n (tested elsewhere)
        for s in b.plan(cfg, ctx):
            got[s.split] = got.get(s.split, 0) + s.n
    else:
        for s in b.plan(cfg, ctx):
            got[s.split] = got.get(s.split, 0) + len(b.build_shard(cfg, s, ctx))
    assert got == rows
    text = (REPO / "datasets" / name / "README.md").read_text()
    for split, n in rows.items():  # the table in the card body says the same
        assert f"| {split} |" in text and f"{n:,} |" in text


def test_end_to_end_build_of_ip02(mirror_dir: Path) -> None:
    """Through the lead's pipeline: manifest splits include the few-shot splits, ids are unique."""
    build_mod = pytest.importorskip("dynfm.data.build")
    m = build_mod.build_dataset("cartpole-ip02-hw", mirror=mirror_dir, progress=False, offline=True)
    splits = {k: m.split_ids(k) for k in m.data["splits"]}
    assert {k: len(v) for k, v in splits.items()} == {"test": 114, "fewshot-train": 28, "fewshot-test": 86}
    all_ids = [i for v in splits.values() for i in v]
    assert len(all_ids) == len(set(all_ids))
    assert m.data["summary"]["counts"]["windows"] == 114
    assert len(m.data["upstream"]) == 4
