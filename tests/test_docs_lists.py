"""The lists a newcomer reads in docs/submitting.md and README.md name what the code has.

A model, protocol or kind added to the catalog, ``benchmark/`` or `dynfm.harness.submission`
fails here until the guide names it: the lists are hand-written prose, checked against the code."""

from __future__ import annotations

import re
from pathlib import Path

from dynfm.harness.protocol_files import builtin_protocols
from dynfm.harness.submission import KINDS
from dynfm.models import catalog

REPO = Path(__file__).resolve().parents[1]
SUBMITTING = (REPO / "docs" / "submitting.md").read_text(encoding="utf-8")


def _paragraph(text: str, start: str) -> str:
    """The paragraph that begins with ``start``."""
    assert start in text, f"docs/submitting.md: no paragraph starting {start!r}"
    return text.split(start, 1)[1].split("\n\n", 1)[0]


def test_the_guide_names_every_builtin_model() -> None:
    para = _paragraph(SUBMITTING, "run). `--model` also takes")
    missing = [n for n in catalog.names() if f"`{n}`" not in para]
    assert not missing, f"docs/submitting.md (section 2, --model): built-ins not named: {missing}"


def test_the_guide_names_every_protocol() -> None:
    para = _paragraph(SUBMITTING, "Protocols (`benchmark/*.yaml`")
    missing = [n for n in builtin_protocols() if f"`{n}`" not in para]
    assert not missing, f"docs/submitting.md (section 2, Protocols): protocols of benchmark/ not named: {missing}"


def test_the_submission_template_lists_every_kind() -> None:
    line = next(ln for ln in SUBMITTING.splitlines() if ln.startswith("kind:"))
    listed = [k.strip() for k in line.split("#", 1)[1].split("|")]
    assert sorted(listed) == sorted(KINDS), f"docs/submitting.md: the template's kind comment {line!r}"
    assert all(f'"{k}"' in SUBMITTING for k in KINDS)  # the Python attribute's list too


def test_the_readme_command_list_names_every_subcommand_and_protocol() -> None:
    from dynfm.cli import build_parser

    readme = (REPO / "README.md").read_text(encoding="utf-8")
    block = readme.split("## Command line", 1)[1].split("```", 2)[1]
    parser = build_parser()
    groups = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")  # noqa: SLF001
    for group, sub in groups.choices.items():
        assert re.search(rf"^dynfm {group}\b", block, flags=re.M), f"README.md command list: no `dynfm {group}`"
        inner = [a for a in sub._actions if a.__class__.__name__ == "_SubParsersAction"]  # noqa: SLF001
        for name in inner[0].choices if inner else []:
            assert re.search(rf"^dynfm {group} .*\b{re.escape(name)}\b", block, flags=re.M), (
                f"README.md command list: `dynfm {group} {name}` not shown"
            )
    protocols = block.split("--protocol ", 1)[1].split()[0].split("|")
    assert set(builtin_protocols()) <= set(protocols), "README.md command list: bench run's protocols"


def test_train_pretrain_help_names_every_transformer_preset(capsys) -> None:  # noqa: ANN001
    import pytest

    from dynfm.cli import main
    from dynfm.networks.transformer import PRESETS

    with pytest.raises(SystemExit):
        main(["train", "pretrain", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    missing = [name for name in PRESETS if f"{name}," not in text and f"{name} " not in text]
    assert not missing, f"`dynfm train pretrain --help`: --model does not name {missing}"
