"""docs/submitting.md, "Bring your own rig in three commands": exactly those commands, on recordings written here.

The user's folder is a temp folder with the recordings the section describes and the protocol file
it shows; ``$DYNFM_HOME`` is private. The three commands are taken from the doc, not retyped, and
run through the real CLI; afterwards no file of the checkout may have changed (a board built
elsewhere never touches the committed ``leaderboard/``, an import never writes into ``datasets/``).
"""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest
import yaml

from dynfm.cli import main
from test_docs_commands import own_rig_commands
from test_harness_transfer import write_rig

REPO = Path(__file__).resolve().parents[1]
SKIP = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis", "runs"}


def checkout_files() -> dict[str, tuple[int, int]]:
    """(mtime_ns, size) of every file of the checkout, build and cache folders left out."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(REPO):
        dirnames[:] = [d for d in dirnames if d not in SKIP and not d.endswith(".egg-info")]
        for name in filenames:
            st = os.stat(os.path.join(dirpath, name))
            out[os.path.relpath(os.path.join(dirpath, name), REPO)] = (st.st_mtime_ns, st.st_size)
    return out


def section_yaml(doc: Path) -> str:
    text = doc.read_text(encoding="utf-8")
    block = next(b for b in re.findall(r"```yaml\n(.*?)```", text, flags=re.S) if b.startswith("# my-rig-transfer"))
    return block


def test_the_section_shows_import_run_and_build() -> None:
    cmds = own_rig_commands()
    assert [c.split()[1:3] for c in cmds] == [["datasets", "import"], ["bench", "run"], ["leaderboard", "build"]]
    assert "--protocol my-rig-transfer.yaml" in cmds[1] and "--out my-board" in cmds[2]
    # the protocol file shown there is the example of docs/protocols.md, not a second version of it
    assert section_yaml(REPO / "docs" / "submitting.md") == section_yaml(REPO / "docs" / "protocols.md")


def test_bring_your_own_rig_in_three_commands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture) -> None:
    user = tmp_path / "user"
    write_rig(user / "my-rig-runs", n_runs=6, seed=100)  # the section's columns, force in N, 50 Hz
    (user / "my-rig-transfer.yaml").write_text(section_yaml(REPO / "docs" / "submitting.md"))
    monkeypatch.setenv("DYNFM_HOME", str(tmp_path / "home"))
    monkeypatch.delenv("DYNFM_DATASETS", raising=False)
    monkeypatch.delenv("DYNFM_BENCHMARK", raising=False)
    monkeypatch.chdir(user)
    before = checkout_files()
    outputs = []
    for cmd in own_rig_commands():
        argv = shlex.split(cmd)[1:]
        if argv[:2] == ["bench", "run"]:
            argv.append("--no-progress")
        if argv[:2] == ["datasets", "import"]:
            argv.append("--quiet")
        rc = main(argv)
        out = capsys.readouterr()
        assert rc == 0, f"`{cmd}` exited {rc}:\n{out.out}\n{out.err}"
        outputs.append(out.out)
    imported, ran, built = outputs
    definition = tmp_path / "home" / "definitions" / "my-cartpole"
    assert f"wrote {definition / 'config.yaml'} (my-cartpole@v1, 6 runs)" in imported
    assert "built my-cartpole@v1: test " in imported
    assert "6 runs in the matrix, 0 already done, 6 ok" in ran
    assert "my-board: leaderboard of 1 submission(s)" in built
    board = user / "my-board"
    assert {"README.md", "index.html", "leaderboard.csv"} <= {p.name for p in board.iterdir()}
    readme = (board / "README.md").read_text()
    assert "## Protocol `my-rig-transfer`" in readme and "my-cartpole@v1" in readme
    recs = [yaml.safe_load(line) for line in (user / "my-results" / "lr" / "results.jsonl").read_text().splitlines()]
    assert {(r["dataset"], r["train_dataset"], r["train_preset"]) for r in recs} == {
        ("my-cartpole@v1", "cartpole-random-pink@v1", "small")
    }
    assert checkout_files() == before, "the three commands changed files of the checkout"
