"""Every command shown in README.md and docs/*.md is run here, so a doc cannot drift from the CLI.

Commands are taken from the fenced shell blocks and from inline code spans that start with
``dynfm``; the README's Python example runs too. Each is run for real, smoke-sized, in a sandbox
folder (the how-to-submit model written from docs/submitting.md, a copy of README.md), except:

* synopsis lines (``a | b``, placeholders such as ``ID``, ``SPEC``, ``[...]``): every subcommand
  they name must answer ``--help``, every protocol they list must load;
* GPU or hours-long commands (``--device cuda``, ``--protocol paper`` runs): parsed by the real
  CLI parser, their protocol loaded and, for ``bench run``, the model spec resolved — not run;
* ``make`` targets: ``make -n TARGET`` (a dry run) must succeed — ``make test`` runs this file;
* the commands of docs/submitting.md's "Bring your own rig in three commands": they need the
  recordings that section describes, so tests/test_bring_your_own_rig.py runs them, on recordings
  it writes, and checks that the checkout is left unchanged.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

from dynfm.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
PLACEHOLDER = re.compile(r"(^|\s)([A-Z][A-Z_]*|\S*…\S*|\.\.\.|\[.*\])(\s|$)")


def shown_commands() -> list[tuple[str, str]]:
    """(where, command) of every shell command shown in the docs, in order of appearance."""
    out: list[tuple[str, str]] = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for m in re.finditer(r"```(\w*)\n(.*?)```", text, flags=re.S):
            if m.group(1) not in ("", "sh", "bash", "console"):
                continue
            for line in m.group(2).splitlines():
                cmd = line.split("  #")[0].split(" # ")[0].strip()
                if cmd.startswith(("dynfm ", "make ")):
                    out.append((doc.name, cmd))
                    BLOCK.add(cmd)
        prose = re.sub(r"```.*?```", "", text, flags=re.S)
        out += [(doc.name, c.strip()) for c in re.findall(r"`(dynfm [^`]+)`", prose)]
    seen: set[str] = set()
    return [(w, c) for w, c in out if not (c in seen or seen.add(c))]


BLOCK: set[str] = set()  # commands shown in a shell block (invocations), as opposed to named in prose


def own_rig_commands() -> list[str]:
    """The shell commands of "Bring your own rig in three commands" (docs/submitting.md), in order."""
    text = (REPO / "docs" / "submitting.md").read_text(encoding="utf-8")
    section = text.split("## Bring your own rig in three commands", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```sh\n(.*?)```", section, flags=re.S)
    return [line.strip() for b in blocks for line in b.splitlines() if line.strip().startswith("dynfm ")]


OWN_RIG = set(own_rig_commands())


def kind(cmd: str) -> str:
    """make | synopsis (a usage line, or a command named in prose) | parse (GPU, hours) | own-rig | run."""
    if cmd.startswith("make "):
        return "make"
    if cmd in OWN_RIG:
        return "own-rig"
    toks = cmd.split()[1:]
    if "|" in cmd or PLACEHOLDER.search(" ".join(toks)):
        return "synopsis"
    if cmd not in BLOCK and all(not t.startswith("-") for t in toks) and len(toks) <= 2:
        return "synopsis"  # `dynfm bench run`, `dynfm train card` in prose: the command's name
    if cmd not in BLOCK and toks[-1].startswith("--"):
        try:
            with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
                build_parser().parse_args(toks)
        except SystemExit:
            return "synopsis"  # `dynfm leaderboard build --readme` in prose: an option's name
    if "--device cuda" in cmd or (toks[:2] == ["bench", "run"] and "--protocol paper" in cmd):
        return "parse"
    return "run"


COMMANDS = shown_commands()


def test_the_docs_show_the_commands_we_expect_to_check() -> None:
    cmds = [c for _, c in COMMANDS]
    assert "dynfm plot mse-range --dataset cartpole-hw" in cmds
    assert "dynfm bench run --model my_model.py:LastValue --protocol smoke" in cmds
    assert {kind(c) for c in cmds} == {"make", "synopsis", "parse", "own-rig", "run"}
    assert len(OWN_RIG) == 3


def _subcommands(cmd: str) -> list[list[str]]:
    """The subcommand paths a synopsis names: ``dynfm datasets list | get ID`` → [datasets list], [datasets get]."""
    words = cmd.split()[1:]
    group, rest = words[0], " ".join(words[1:])
    paths = []
    for alt in re.split(r"\s\|\s", rest):  # spaced bars separate subcommands; `smoke|quick` are values
        first = alt.split()[0] if alt.split() else ""
        if re.fullmatch(r"[a-z][a-z-]*", first):
            paths.append([group, first])
    return paths or [[group]]


@pytest.mark.parametrize(("where", "cmd"), [x for x in COMMANDS if kind(x[1]) == "synopsis"])
def test_synopsis_lines_name_real_subcommands_and_options(
    where: str, cmd: str, capsys: pytest.CaptureFixture
) -> None:
    from dynfm.harness.protocol_files import load_protocol

    for path in _subcommands(cmd):
        with pytest.raises(SystemExit) as exc:
            main([*path, "--help"])
        help_text = capsys.readouterr().out
        assert exc.value.code == 0, f"{where}: `dynfm {' '.join(path)} --help` failed (from `{cmd}`)"
        if len(_subcommands(cmd)) == 1:
            for flag in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", cmd):
                assert flag in help_text, f"{where}: `{cmd}` shows {flag}, which `dynfm {' '.join(path)}` lacks"
    m = re.search(r"--protocol ([a-z0-9|-]+)", cmd)
    if m and "|" in m.group(1):
        for name in m.group(1).split("|"):
            load_protocol(name)


@pytest.mark.parametrize(("where", "cmd"), [x for x in COMMANDS if kind(x[1]) == "parse"])
def test_gpu_and_paper_commands_parse(where: str, cmd: str) -> None:
    from dynfm.harness.protocol_files import load_protocol
    from dynfm.models.registry import get

    args = build_parser().parse_args(shlex.split(cmd)[1:])
    if getattr(args, "protocol", None):
        load_protocol(args.protocol)
    models = getattr(args, "model", None) or []
    for name in [models] if isinstance(models, str) else models:
        if name != "all":
            assert get(name) is not None


@pytest.mark.parametrize(("where", "cmd"), [x for x in COMMANDS if kind(x[1]) == "make"])
def test_make_targets_exist(where: str, cmd: str) -> None:
    if shutil.which("make") is None:
        pytest.skip("make not installed")
    run = subprocess.run(["make", "-n", *cmd.split()[1:]], cwd=REPO, capture_output=True, text=True)
    assert run.returncode == 0, f"{where}: `{cmd}`: {run.stderr}"


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A user's folder: the how-to-submit model as my_model.py and a copy of the README."""
    box = tmp_path_factory.mktemp("user")
    guide = (REPO / "docs" / "submitting.md").read_text(encoding="utf-8")
    code = next(b for b in re.findall(r"```python\n(.*?)```", guide, flags=re.S) if "# my_model.py" in b)
    (box / "my_model.py").write_text(code)
    shutil.copyfile(REPO / "README.md", box / "README.md")
    return box


def _run_order(cmd: str) -> int:
    """Results must exist before they are validated, built or plotted."""
    return 0 if cmd.startswith(("dynfm datasets", "dynfm bench run")) else 1


RUN = sorted((x for x in COMMANDS if kind(x[1]) == "run"), key=lambda x: _run_order(x[1]))


@pytest.mark.parametrize(("where", "cmd"), RUN)
def test_documented_commands_run(
    where: str, cmd: str, sandbox: Path, mirror_dir: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture,
) -> None:
    monkeypatch.chdir(sandbox)
    argv = shlex.split(cmd)[1:]
    if argv[:2] == ["bench", "run"]:
        argv.append("--no-progress")
    if argv[:2] == ["datasets", "build"]:
        argv.append("--quiet")
    if argv[:2] == ["bench", "plan"] and "--device" not in argv:
        argv.append("--no-timing")  # timing a step is test_harness_plan's; here the command and its counts
    rc = main(argv)
    out = capsys.readouterr()
    assert rc == 0, f"{where}: `{cmd}` exited {rc}:\n{out.out}\n{out.err}"


def test_readme_python_example_runs(sandbox: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    (code,) = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "load_dataset" in b]
    monkeypatch.chdir(sandbox)
    scope: dict = {}
    exec(compile(code, "README.md (python example)", "exec"), scope)  # noqa: S102 - our own README
    assert len(scope["train"]) > 0 and len(scope["test"]) > 0
