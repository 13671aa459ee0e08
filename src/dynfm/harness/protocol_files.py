"""Finding and loading protocol files: profile names, paths, the protocols that ship with dynfm.

A ``--protocol`` value is a profile name (looked up in `benchmark_dirs`) or the path of a YAML
file; `load_protocol` reads it (``yaml.safe_load``: no code runs) and validates it with
`dynfm.harness.protocol.parse_protocol`. `protocol_loader` resolves the names records carry to
protocols, files given on the command line first.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from dynfm.fileio import read_yaml
from dynfm.harness.protocol import Protocol, ProtocolError, parse_protocol


def benchmark_dirs() -> list[Path]:
    """Where profile names are looked up: ``$DYNFM_BENCHMARK``, ``./benchmark``, the source checkout."""
    out = []
    env = os.environ.get("DYNFM_BENCHMARK")
    if env:
        out.append(Path(env))
    out.append(Path.cwd() / "benchmark")
    for parent in Path(__file__).resolve().parents:
        if (parent / "benchmark").is_dir() and (parent / "pyproject.toml").exists():
            out.append(parent / "benchmark")
            break
    return out


def find_protocol(name_or_path: str | os.PathLike) -> Path:
    """A profile name (``smoke``) or a path to a YAML file → the file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.exists():
            raise FileNotFoundError(f"{p}: protocol file not found")
        return p
    for d in benchmark_dirs():
        cand = d / f"{name_or_path}.yaml"
        if cand.exists():
            return cand
    known = ", ".join(builtin_protocols()) or "none"
    for d in benchmark_dirs():
        if (d / "control" / f"{name_or_path}.yaml").exists():  # a closed-loop protocol: another command runs it
            raise FileNotFoundError(
                f"protocol {str(name_or_path)!r} is a closed-loop protocol ({d / 'control'}): run it with "
                f"`dynfm control run --model MODEL --protocol {name_or_path}`; docs/control.md gives what each "
                f"controller costs. Open-loop protocols: {known}"
            )
    raise FileNotFoundError(
        f"protocol {str(name_or_path)!r} not found in {', '.join(str(d) for d in benchmark_dirs())} "
        f"(give a profile name — {known} — or the path of your protocol file, e.g. --protocol my-rig.yaml)"
    )


def load_protocol(name_or_path: str | os.PathLike) -> Protocol:
    """Load and validate a protocol by profile name or path (``yaml.safe_load``: no code runs)."""
    path = find_protocol(name_or_path)
    raw = read_yaml(path, ProtocolError)
    return parse_protocol(raw, str(path))


def builtin_protocols() -> list[str]:
    """Profile names of the protocols that ship with dynfm (``benchmark/*.yaml`` of the checkout).

    The one list the CLI's help and messages are built from, so they never name a protocol that
    is not there or miss one that is."""
    for d in reversed(benchmark_dirs()):  # the checkout's folder is the last one searched
        if (d.parent / "pyproject.toml").exists():
            return sorted(p.stem for p in d.glob("*.yaml"))
    return []


def is_protocol_path(value: str | os.PathLike) -> bool:
    """A ``--protocol`` value that is a file path rather than a profile name."""
    p = Path(value)
    return p.suffix in (".yaml", ".yml") or len(p.parts) > 1


def protocol_loader(
    values: list[str] | None, fallback: Callable[[str], Protocol] | None = None
) -> tuple[list[str] | None, Callable[[str], Protocol]]:
    """``--protocol`` values (profile names or file paths) → (protocol names, loader by name).

    Records name their protocol by name only; a protocol of one's own (an imported rig, a transfer)
    lives in a file outside ``benchmark/``, so the leaderboard looks a name up in the given files
    first and falls back to ``benchmark/`` (``fallback``, default `load_protocol`). Two files of one
    name are an error naming both."""
    base = fallback or load_protocol
    if not values:
        return None, base
    given: dict[str, Protocol] = {}
    names: list[str] = []
    for v in values:
        if is_protocol_path(v):
            proto = load_protocol(v)
            other = given.get(proto.name)
            if other is not None and other.path != proto.path:
                raise ProtocolError(
                    f"{proto.path}: field 'name': {proto.name!r} is also the name of {other.path}; "
                    "records name their protocol, so two files of one name cannot be told apart"
                )
            given[proto.name] = proto
            names.append(proto.name)
        else:
            names.append(str(v))

    def load(name: str) -> Protocol:
        return given[name] if name in given else base(name)

    return names, load
