"""The house matches its plan: no private names across modules, no import cycles, one catalog of models.

The layers themselves are import-linter's contract (pyproject.toml ``[tool.importlinter]``, run by
``make test``); this file checks what import-linter has no contract for, and that everything that
lists the built-in models agrees with the catalog their classes make (`dynfm.models.catalog`).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import grimp
import pytest
import yaml

from dynfm.harness.submission import KINDS
from dynfm.models import catalog
from dynfm.networks.model_folder import RELEASE_ENV

REPO = Path(__file__).resolve().parents[1]
SOURCES = sorted((REPO / "src" / "dynfm").rglob("*.py")) + sorted((REPO / "perf").glob("*.py"))


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO / "src").with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def test_no_module_imports_another_modules_private_names() -> None:
    """``from dynfm.x import _name`` reaches behind another module's interface; make the name public."""
    bad = []
    for path in SOURCES:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        own = _module_name(path) if path.is_relative_to(REPO / "src") else None
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("dynfm"):
                if node.module == own:
                    continue
                for alias in node.names:
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        bad.append(f"{path.relative_to(REPO)}:{node.lineno}: from {node.module} import {alias.name}")
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)


def test_no_import_cycles_between_modules() -> None:
    """Every import, function-local ones included (grimp reads them all), points one way."""
    graph = grimp.build_graph("dynfm", include_external_packages=False)
    cycles = []
    for module in sorted(graph.modules):
        for imported in graph.find_modules_directly_imported_by(module):
            if imported != module and graph.chain_exists(importer=imported, imported=module):
                cycles.append(f"{module} <-> {imported}")
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


@pytest.mark.parametrize("name", catalog.names())
def test_every_builtin_class_describes_itself(name: str) -> None:
    e = catalog.entry(name)
    assert e.cls.name == name, f"{e.cls.__name__}.name is {e.cls.name!r}, catalog key {name!r}"
    assert e.kind in KINDS
    if e.release is not None:
        assert e.release in RELEASE_ENV, f"{name}: release {e.release!r} has no environment variable"
    assert (e.kind in ("fine-tuned", "zero-shot")) == bool(e.pretraining_data), name


def test_baseline_configs_agree_with_the_catalog() -> None:
    for cfg_path in sorted((REPO / "baselines").glob("*/config.yaml")):
        cfg = yaml.safe_load(cfg_path.read_text())
        name = cfg_path.parent.name
        if name not in catalog.BUILTINS:  # a release folder (weights only) has no config.yaml
            continue
        assert cfg["model"] == name, f"{cfg_path}: model {cfg['model']!r}"
        assert cfg.get("kind", catalog.entry(name).kind) == catalog.entry(name).kind, f"{cfg_path}: field 'kind'"


def test_makefile_publishes_the_published_builtins() -> None:
    text = (REPO / "Makefile").read_text()
    m = re.search(r"^PUBLISH_MODELS \?= (.+)$", text, re.M)
    assert m, "Makefile: no PUBLISH_MODELS line"
    assert sorted(m.group(1).split()) == sorted(catalog.published())
    loops = set()
    for var in ("STEP_MODELS", "R1_MODELS"):
        got = re.search(rf"^{var} \?= (.+)$", text, re.M)
        assert got, f"Makefile: no {var} line"
        loops |= set(got.group(1).split())
    assert loops == set(catalog.published()), "every published built-in runs on some protocol of make publish"


def test_architecture_doc_names_every_builtin() -> None:
    text = (REPO / "docs" / "ARCHITECTURE.md").read_text()
    missing = [n for n in catalog.names() if f"`{n}`" not in text]
    assert not missing, f"docs/ARCHITECTURE.md does not name {missing}"


def test_bench_plan_counts_the_steps_the_model_counts() -> None:
    """`dynfm bench plan` asks the class; fnn's own rule is min(ceil(windows / batch), steps_per_epoch)."""
    fnn = catalog.entry("fnn")
    assert fnn.planned_fit_steps(400, {}, traj_len=64) == 100 * 50  # 400·32 windows / 256 = 50 per epoch
    assert fnn.planned_fit_steps(400, {"max_steps": 7}, traj_len=64) == 7
    assert catalog.entry("lr").planned_fit_steps(400, {}) is None
