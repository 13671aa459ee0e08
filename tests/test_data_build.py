"""Builds: killed half-way and resumed, parallel over processes, on a local Ray instance."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from dynfm.data.build import PARTS, build_dataset

REPO = Path(__file__).resolve().parents[1]
SPEC = "rkhs-control"


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory):
    """An uninterrupted serial build in a private cache."""
    home = tmp_path_factory.mktemp("ref-home")
    old = os.environ["DYNFM_HOME"]
    os.environ["DYNFM_HOME"] = str(home)
    try:
        return build_dataset(SPEC, preset="small", progress=False)
    finally:
        os.environ["DYNFM_HOME"] = old


def test_killed_build_resumes_to_the_same_manifest(tmp_path: Path, reference) -> None:
    home = tmp_path / "home"
    env = {**os.environ, "DYNFM_HOME": str(home), "OMP_NUM_THREADS": "1"}
    parts = home / "datasets" / SPEC / "v1+small" / PARTS
    proc = subprocess.Popen(
        [sys.executable, "-m", "dynfm.cli", "datasets", "build", SPEC, "--preset", "small", "--quiet"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(parts.glob("*.parquet"))) < 1:
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = len(list(parts.glob("*.parquet")))
    assert not (parts.parent / "manifest.json").exists(), "a killed build must not leave a manifest"
    assert done_before >= 1, "the build should have finished at least one shard before the kill"
    # leave a half-written temp file as a kill would, and resume
    (parts / ".train-00001.parquet.999.tmp").write_bytes(b"PAR1 half")
    out = subprocess.run(
        [sys.executable, "-m", "dynfm.cli", "datasets", "build", SPEC, "--preset", "small", "--quiet"],
        env=env, capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    from dynfm.data.manifest import Manifest

    resumed = Manifest.load(parts.parent / "manifest.json")
    assert resumed.sha256 == reference.sha256
    assert not parts.exists()


def test_corrupt_part_is_rebuilt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reference) -> None:
    monkeypatch.setenv("DYNFM_HOME", str(tmp_path))
    parts = tmp_path / "datasets" / SPEC / "v1+small" / PARTS
    parts.mkdir(parents=True)
    (parts / "train-00000.parquet").write_bytes(b"not parquet at all")
    assert build_dataset(SPEC, preset="small", progress=False).sha256 == reference.sha256


def test_process_workers_give_identical_bytes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reference) -> None:
    monkeypatch.setenv("DYNFM_HOME", str(tmp_path))
    assert build_dataset(SPEC, preset="small", workers=2, progress=False).sha256 == reference.sha256


def test_ray_engine_on_a_local_instance(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, reference) -> None:
    ray = pytest.importorskip("ray")
    monkeypatch.setenv("DYNFM_HOME", str(tmp_path))
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        m = build_dataset(SPEC, preset="small", engine="ray", progress=False)
    finally:
        ray.shutdown()
    assert m.sha256 == reference.sha256


def test_a_split_that_comes_out_empty_is_an_error(definitions: Path) -> None:
    import numpy as np
    import yaml

    from dynfm.data.builders import ShardData, ShardSpec, register_builder
    from dynfm.data.trajectory import DataError

    @register_builder("test-empty-val")
    class _Builder:
        def plan(self, cfg, ctx):
            return [ShardSpec("train", 0, 1, n=3), ShardSpec("val", 0, 2, n=0)]

        def build_shard(self, cfg, spec, ctx):
            n = spec.n
            return ShardData(x=np.zeros((n, 4, 1), np.float32), u=np.zeros((n, 4, 1), np.float32),
                             dt=np.ones(n, np.float32), params=["{}"] * n)

    folder = definitions / "tiny"
    folder.mkdir()
    cfg = {"id": "tiny", "version": "v1", "builder": "test-empty-val", "seed": 1, "splits": {},
           "schema": {"L": 4, "d_x": 1, "d_u": 1}}
    (folder / "config.yaml").write_text(yaml.safe_dump(cfg))
    with pytest.raises(DataError, match=r"split\(s\) \['val'\] came out empty"):
        build_dataset("tiny", progress=False)
