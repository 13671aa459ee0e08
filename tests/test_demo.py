"""`make demo` never damages the checkout: its leaderboard step on a fresh copy of the repository.

The copy is the working tree as git sees it (tracked and new, not ignored, files) committed into a
new repository, run with its own ``src/`` and an empty ``DYNFM_HOME``: what a fresh clone is."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _git(cwd: Path, *args: str) -> str:
    env = {**os.environ, "GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@example.invalid",
           "GIT_COMMITTER_NAME": "t", "GIT_COMMITTER_EMAIL": "t@example.invalid"}
    return subprocess.run(["git", *args], cwd=cwd, env=env, check=True, capture_output=True, text=True).stdout


@pytest.fixture(scope="module")
def fresh(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if shutil.which("git") is None:
        pytest.skip("git not installed")
    dst = tmp_path_factory.mktemp("clone") / "dynfm"
    files = _git(REPO, "ls-files", "-co", "--exclude-standard", "-z").split("\0")
    for rel in filter(None, files):
        src = REPO / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)
    shutil.copy2(REPO / ".gitignore", dst / ".gitignore")
    _git(dst, "init", "-q")
    _git(dst, "add", "-A")
    _git(dst, "commit", "-q", "-m", "fresh")
    return dst


def _demo(clone: Path, home: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(clone / "src"), "DYNFM_HOME": str(home), "OMP_NUM_THREADS": "1"}
    env.pop("DYNFM_BENCHMARK", None)
    env.pop("DYNFM_DATASETS", None)
    return subprocess.run([sys.executable, "-m", "dynfm.demo", "--only", "leaderboard"], cwd=clone, env=env,
                          capture_output=True, text=True, timeout=300)


def test_demo_leaderboard_step_leaves_a_fresh_clone_untouched(fresh: Path, tmp_path: Path) -> None:
    run = _demo(fresh, tmp_path / "home")
    assert run.returncode == 0, run.stdout + run.stderr
    assert _git(fresh, "status", "--porcelain") == ""
    assert (fresh / "runs" / "demo" / "leaderboard" / "index.html").exists()
    # the demo ends by saying where the installed command is: .venv/bin is not on a shell's PATH
    last = run.stdout.strip().splitlines()[-2:]
    assert f"{Path(sys.executable).parent / 'dynfm'} --help" in last[0], run.stdout
    assert "source " in last[1] and "activate" in last[1], run.stdout
    # the committed board is what the committed results give (index.html embeds PNGs: not compared)
    assert "differ" not in run.stdout or "index.html" in run.stdout.split("differ")[0], run.stdout
    for name in ("README.md", "leaderboard.csv"):
        assert (fresh / "runs/demo/leaderboard" / name).read_bytes() == (fresh / "leaderboard" / name).read_bytes()
    assert (fresh / "runs/demo/README.md").read_bytes() == (fresh / "README.md").read_bytes()
    assert not (tmp_path / "home" / "datasets").exists()  # validation built nothing


def test_demo_fails_loudly_on_invalid_committed_results_and_writes_nothing(fresh: Path, tmp_path: Path) -> None:
    path = fresh / "leaderboard" / "results" / "lr" / "results.jsonl"
    lines = path.read_text().splitlines()
    rec = json.loads(lines[0])
    rec["dataset_sha256"] = "d" * 64
    path.write_text("\n".join([json.dumps(rec, separators=(",", ":")), *lines[1:]]) + "\n")
    _git(fresh, "commit", "-q", "-am", "a stale record")
    shutil.rmtree(fresh / "runs", ignore_errors=True)
    run = _demo(fresh, tmp_path / "home")
    assert run.returncode != 0
    assert "do not validate" in run.stderr and "d" * 64 in run.stderr and "field 'dataset_sha256'" in run.stderr
    assert _git(fresh, "status", "--porcelain") == ""
    assert not (fresh / "runs" / "demo" / "leaderboard").exists()
