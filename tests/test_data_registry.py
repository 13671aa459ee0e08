"""The additive registry: built-in, ``$DYNFM_DATASETS`` (a list) and the user folder, searched together."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.cli import main
from dynfm.data import registry
from dynfm.data.trajectory import DataError


def write_definition(root: Path, dataset_id: str, title: str = "a lab's rig") -> Path:
    """A minimal definition folder ``root/<id>/config.yaml`` (enough to resolve, not to build)."""
    folder = root / dataset_id
    folder.mkdir(parents=True)
    cfg = {
        "id": dataset_id, "version": "v1", "builder": "recordings", "title": title, "source": "recorded",
        "schema": {"L": 16, "d_x": 1, "d_u": 1, "state_names": ["q"], "state_units": ["rad"],
                   "action_names": ["u"], "action_units": ["V"]},
        "splits": {"by": "run", "val_runs": 1, "test_runs": 1}, "seed": 0,
    }
    (folder / "config.yaml").write_text(yaml.safe_dump(cfg))
    return folder


@pytest.fixture
def home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A private ``$DYNFM_HOME`` (so its user definitions folder is this test's own), no ``$DYNFM_DATASETS``."""
    h = tmp_path / "home"
    monkeypatch.setenv("DYNFM_HOME", str(h))
    monkeypatch.delenv("DYNFM_DATASETS", raising=False)
    return h


def test_a_list_of_folders_adds_to_the_built_in_datasets(tmp_path: Path, home: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    write_definition(a, "rig-a")
    write_definition(b, "rig-b")
    monkeypatch.setenv("DYNFM_DATASETS", os.pathsep.join([str(a), str(b)]))
    ids = {d.id for d in registry.list_datasets()}
    assert {"rig-a", "rig-b", "cartpole-hw", "cartpole-random-pink"} <= ids  # nothing hidden
    assert registry.resolve("rig-b@v1").folder == b / "rig-b"
    assert registry.resolve("cartpole-hw").folder.parent == registry.builtin_root()
    assert [r.origin for r in registry.definitions_roots()] == ["built-in", "DYNFM_DATASETS", "DYNFM_DATASETS"]


def test_the_user_folder_is_always_searched(home: Path) -> None:
    write_definition(home / "definitions", "my-rig")
    d = registry.resolve("my-rig")
    assert d.folder == home / "definitions" / "my-rig"
    assert registry.origin_of(d) == "user"
    assert registry.origin_of(registry.resolve("cartpole-hw")) == "built-in"


def test_the_same_id_in_two_folders_is_an_error_naming_both(tmp_path: Path, home: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    mine = tmp_path / "mine"
    write_definition(mine, "cartpole-hw")  # shadows a built-in id
    write_definition(home / "definitions", "twice")
    write_definition(mine, "twice")
    monkeypatch.setenv("DYNFM_DATASETS", str(mine))
    with pytest.raises(DataError) as exc:
        registry.resolve("cartpole-hw")
    msg = str(exc.value)
    assert str(mine / "cartpole-hw" / "config.yaml") in msg and str(registry.builtin_root() / "cartpole-hw") in msg
    with pytest.raises(DataError, match=r"'cartpole-hw' is defined twice"):
        registry.list_datasets()  # sorted ids: the first duplicate is reported
    with pytest.raises(DataError, match=r"'twice' is defined twice: .*\(DYNFM_DATASETS\) and .*\(user\)"):
        registry.resolve("twice@v1")


def test_a_folder_that_does_not_exist_is_a_clear_error(tmp_path: Path, home: Path,
                                                       monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setenv("DYNFM_DATASETS", os.pathsep.join([str(tmp_path), str(tmp_path / "nope")]))
    with pytest.raises(DataError, match=r"DYNFM_DATASETS: .*nope does not exist"):
        registry.resolve("cartpole-hw")
    assert main(["datasets", "list"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("dynfm: error: DYNFM_DATASETS: ") and "nope" in err and err.count("\n") == 1


def test_list_shows_where_each_definition_comes_from(tmp_path: Path, home: Path, monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture) -> None:
    extra = tmp_path / "lab"
    write_definition(extra, "lab-rig", title="the lab's second rig")
    write_definition(home / "definitions", "my-rig", title="my own rig")
    monkeypatch.setenv("DYNFM_DATASETS", str(extra))
    assert main(["datasets", "list"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line for line in out.splitlines() if "@v" in line.split(" ")[0]}
    assert "DYNFM_DATASETS" in rows["lab-rig@v1"] and "user" in rows["my-rig@v1"]
    assert "built-in" in rows["cartpole-hw@v1"]
    assert f"DYNFM_DATASETS  {extra}" in out and f"user            {home / 'definitions'}" in out


def _runs(folder: Path, n_runs: int = 3, n: int = 60) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for r in range(n_runs):
        t = np.arange(n) * 0.02
        rows = ["t,q,v"] + [f"{t[i]:.3f},{np.sin(t[i] + r):.6f},{np.cos(t[i]):.6f}" for i in range(n)]
        (folder / f"run{r}.csv").write_text("\n".join(rows) + "\n")
    return folder


def test_import_writes_into_the_user_folder_by_default(tmp_path: Path, home: Path) -> None:
    runs = _runs(tmp_path / "runs")
    assert main(["datasets", "import", str(runs), "--id", "my-pend", "--time", "t", "--states", "q",
                 "--actions", "v", "--no-build"]) == 0
    assert (home / "definitions" / "my-pend" / "config.yaml").exists()
    assert registry.resolve("my-pend").folder == home / "definitions" / "my-pend"  # no DYNFM_DATASETS needed


def test_import_of_an_id_defined_elsewhere_is_refused_and_writes_nothing(tmp_path: Path, home: Path,
                                                                        capsys: pytest.CaptureFixture) -> None:
    runs = _runs(tmp_path / "runs")
    assert main(["datasets", "import", str(runs), "--id", "cartpole-hw", "--time", "t", "--states", "q",
                 "--no-build"]) == 2
    err = capsys.readouterr().err
    assert "--id cartpole-hw" in err and str(registry.builtin_root() / "cartpole-hw" / "config.yaml") in err
    assert not (home / "definitions").exists()
