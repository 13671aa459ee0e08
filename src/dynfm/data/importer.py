"""``dynfm datasets import``: a lab's own recordings → a versioned dynfm dataset.

A folder of runs (CSV or Parquet, one run per file) plus a column map (which columns are the
time, the states, the actions) becomes a dataset definition ``<into>/<id>/{config.yaml,
README.md}`` using the generic ``recordings`` builder — the same processing, checks and
split-by-run as the public rigs — and is then built into the cache like any other dataset.
``<into>`` defaults to the user definitions folder ``$DYNFM_HOME/definitions/``, which the
registry always searches beside the built-in datasets (a pip-installed user has no checkout to
write into, and an import must never hide the standard datasets); an id that a built-in or
``$DYNFM_DATASETS`` folder already defines is refused before anything is written.

Versioning: the definition lists every file with its sha256. Importing again with the same files
and options changes nothing; a changed file, an added run or a changed option is refused, naming
what changed, unless ``--new-version`` asks for the next version (``v1`` → ``v2``): one's protocol
files pin ``<id>@v1`` and would silently keep scoring it. The built manifest of each version is
kept at ``<into>/<id>/vN/manifest.json`` so older versions stay reproducible. A file whose content
changes after import is refused at build time with both hashes.

The column map comes from flags (``--time t --states x,x_dot --actions u``) or a YAML file
(``--map map.yaml`` with keys ``time``, ``states``, ``actions``, optional ``derive``,
``unwrap``, ``state_names``, ``state_units``, ``action_names``, ``action_units``). The names and
units are the dataset's schema — what a transfer protocol compares with the dataset it trains on
(`dynfm.harness.protocol`); they default to the column names and ``-``. A map naming a column
that a file lacks is an error before anything is written, naming the files.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import yaml

from dynfm.data.build import build_dataset
from dynfm.data.builders.recordings_process import Processing
from dynfm.data.registry import ENV_DEFINITIONS, definitions_roots, user_root
from dynfm.data.trajectory import DataError, hf_data_files
from dynfm.fileio import atomic_path, atomic_write_text, sha256_file

RUN_SUFFIXES = (".csv", ".parquet", ".pq")
ID_RE = re.compile(r"^[a-z0-9][a-z0-9-]*$")


def find_runs(folder: Path) -> list[Path]:
    """Every CSV/Parquet file under ``folder``, sorted by relative path."""
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: not a folder of recordings")
    runs = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in RUN_SUFFIXES)
    if not runs:
        raise DataError(f"{folder}: no .csv or .parquet files found")
    return runs


def header_of(path: Path) -> list[str]:
    """Column names of a run without reading its data."""
    if path.suffix.lower() in (".parquet", ".pq"):
        return list(pq.read_schema(path).names)
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.strip() and not line.lstrip().startswith("#"):
                return [h.strip() for h in line.split(",")]
    return []


def _split_list(value: str | None) -> list[str]:
    return [s.strip() for s in value.split(",") if s.strip()] if value else []


def column_map(args: argparse.Namespace) -> dict[str, Any]:
    """The column map from ``--map FILE`` and/or flags (flags win)."""
    cmap: dict[str, Any] = {}
    if args.map:
        path = Path(args.map)
        try:
            loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, yaml.YAMLError) as exc:
            raise DataError(f"{path}: cannot read the column map ({exc})") from exc
        if not isinstance(loaded, dict):
            raise DataError(f"{path}: the column map must be a mapping with time, states, actions")
        cmap.update(loaded)
    if args.time:
        cmap["time"] = args.time
    if args.states:
        cmap["states"] = _split_list(args.states)
    if args.actions is not None:
        cmap["actions"] = _split_list(args.actions)
    for item in args.derive or []:
        name, _, src = item.partition("=")
        if not name or not src:
            raise DataError(f"--derive {item!r}: expected NAME=COLUMN (a velocity estimated from COLUMN)")
        cmap.setdefault("derive", {})[name] = {"from": src}
    if args.unwrap:
        cmap["unwrap"] = _split_list(args.unwrap)
    for key in ("state_names", "state_units", "action_names", "action_units"):
        flag = getattr(args, key, None)
        if flag:
            cmap[key] = _split_list(flag)
        elif isinstance(cmap.get(key), str):
            cmap[key] = _split_list(cmap[key])
    for key in ("time", "states"):
        if not cmap.get(key):
            raise DataError(f"column map: '{key}' is required (--{key} or --map FILE)")
    if isinstance(cmap["states"], str):
        cmap["states"] = _split_list(cmap["states"])
    if isinstance(cmap.get("actions"), str):
        cmap["actions"] = _split_list(cmap["actions"])
    return cmap


def check_columns(folder: Path, runs: list[Path], cmap: dict[str, Any]) -> None:
    """Every column the map names must exist in every run; the error names the files."""
    derived = set((cmap.get("derive") or {}).keys())
    need = [cmap["time"], *[s for s in cmap["states"] if s not in derived], *(cmap.get("actions") or [])]
    need += [d["from"] if isinstance(d, dict) else d for d in (cmap.get("derive") or {}).values()]
    problems = []
    for p in runs:
        have = set(header_of(p))
        missing = [c for c in dict.fromkeys(need) if c not in have]
        if missing:
            problems.append(f"{p.relative_to(folder)}: missing {missing} (has {sorted(have)})")
    if problems:
        more = f" … and {len(problems) - 5} more" if len(problems) > 5 else ""
        raise DataError(
            f"column map names columns that {len(problems)} of {len(runs)} file(s) lack: "
            + "; ".join(problems[:5]) + more
        )


def make_config(args: argparse.Namespace, folder: Path, runs: list[Path], cmap: dict[str, Any]) -> dict[str, Any]:
    """The dataset definition (without version) for the import."""
    states = list(cmap["states"])
    actions = list(cmap.get("actions") or [])
    gen: dict[str, Any] = {
        "format": "auto",
        "root": str(folder.resolve()),
        "time": cmap["time"],
        "states": states,
        "actions": actions,
        "stride": args.stride,
        "skip_rows": args.skip_rows,
        "gap_tolerance": args.gap_tolerance,
        "on_bad_file": "refuse",
        "params": {"rig": args.title or args.id, "imported_from": str(folder.resolve())},
        "files": [{"path": p.relative_to(folder).as_posix(), "sha256": sha256_file(p)} for p in runs],
    }
    if cmap.get("derive"):
        gen["derive"] = {k: (v if isinstance(v, dict) else {"from": v}) for k, v in cmap["derive"].items()}
    if cmap.get("unwrap"):
        gen["unwrap"] = list(cmap["unwrap"])
    if args.resample_factor > 1:
        gen["resample"] = {"factor": args.resample_factor}
    if args.cutoff_hz is not None:
        gen["filter"] = {"cutoff_hz": args.cutoff_hz, "order": 4}
    n = len(runs)
    protocol: dict[str, Any] = {"fractions": [0.02, 0.1, 1.0], "repeats": 20}
    if args.split_by == "folder":
        splits: dict[str, Any] = {"by": "folder", "folders": {"train": "train", "val": "val", "test": "test"}}
    elif args.split_by == "test":  # a rig only evaluated on (a transfer protocol's test side)
        splits = {"by": "file", "test": "all"}
        protocol = {"fractions": [], "repeats": 0}
    else:
        n_test = args.test_runs if args.test_runs is not None else (max(1, round(0.1 * n)) if n >= 3 else 0)
        n_val = args.val_runs if args.val_runs is not None else (max(1, round(0.1 * n)) if n >= 3 else 0)
        splits = {"by": "run", "val_runs": n_val, "test_runs": n_test}
    names = list(cmap.get("state_names") or states)
    units = list(cmap.get("state_units") or ["-"] * len(states))
    anames = list(cmap.get("action_names") or actions or ["none"])
    aunits = list(cmap.get("action_units") or ["-"] * max(1, len(actions)))
    for key, got, want in (("state_names", names, len(states)), ("state_units", units, len(states)),
                           ("action_names", anames, max(1, len(actions))),
                           ("action_units", aunits, max(1, len(actions)))):
        if len(got) != want:
            raise DataError(f"column map: '{key}' has {len(got)} entries {got}, but there are {want} "
                            f"{'states' if key.startswith('state') else 'action channels'}")
    cfg = {
        "id": args.id,
        "builder": "recordings",
        "title": args.title or f"Imported recordings from {folder.name}",
        "source": "recorded",
        "has_simulator": False,
        "schema": {
            "L": args.L, "d_x": len(states), "d_u": max(1, len(actions)),
            "state_names": names, "state_units": units,
            "action_names": anames, "action_units": aunits,
        },
        "generator": gen,
        "splits": splits,
        "runs_per_shard": 100,
        "seed": args.seed,
        "protocol": protocol,
    }
    Processing.from_config(cfg)  # fail now, not at build time
    return cfg


def _changes(old: Any, new: Any, where: str = "") -> list[str]:
    """The fields in which two definitions differ, by dotted path (``generator.stride: 32 -> 16``)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in [*old, *(k for k in new if k not in old)]:
            out += _changes(old.get(k), new.get(k), f"{where}.{k}" if where else str(k))
        return out
    if old == new:
        return []
    if where == "generator.files":  # a list of (path, sha256): say which files, not the whole list
        a = {f["path"]: f["sha256"] for f in old or []}
        b = {f["path"]: f["sha256"] for f in new or []}
        diff = sorted(p for p in {*a, *b} if a.get(p) != b.get(p))
        return [f"generator.files: {len(diff)} file(s) added, removed or changed ({', '.join(diff[:3])}"
                f"{', …' if len(diff) > 3 else ''})"]
    return [f"{where}: {json.dumps(old)} -> {json.dumps(new)}"]


def _version_for(folder: Path, cfg: dict[str, Any], new_version: bool = False) -> tuple[str, bool]:
    """(version, changed): the existing version when nothing changed; the next one only when asked.

    A changed file or option would make a new version of the same id, and every protocol file that
    names ``<id>@<old>`` would still score the old one: without ``new_version`` (``--new-version``)
    that is an error naming what changed, the existing version and both ways on, never a silent
    ``@v2`` while one's protocol pins ``@v1``."""
    path = folder / "config.yaml"
    if not path.exists():
        return "v1", True
    old = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    old_version = str(old.get("version", "v0"))
    changes = _changes({k: v for k, v in old.items() if k != "version"}, json.loads(json.dumps(cfg)))
    if not changes:
        return old_version, False
    m = re.match(r"^v(\d+)$", old_version)
    version = f"v{int(m.group(1)) + 1 if m else 1}"
    if not new_version:
        listed = "; ".join(changes[:5]) + ("; …" if len(changes) > 5 else "")
        raise DataError(
            f"{path}: {cfg['id']}@{old_version} is already defined here, from other files or options ({listed}). "
            f"Importing this would define {cfg['id']}@{version}, while protocol files naming {cfg['id']}@{old_version} "
            f"keep scoring {old_version}. Re-run with --new-version to write {cfg['id']}@{version} "
            f"({old_version} stays resolvable), or with {old_version}'s files and options to keep it."
        )
    return version, True


def card_text(cfg: dict[str, Any], n_runs: int) -> str:
    """A Hugging Face dataset card for an imported dataset."""
    header = {
        "pretty_name": cfg["title"],
        "tags": ["dynamical-systems", "time-series", "dynfm", "recordings"],
        "configs": [{"config_name": "default", "data_files": hf_data_files()}],
    }
    g = cfg["generator"]
    return (
        "---\n" + yaml.safe_dump(header, sort_keys=False) + "---\n\n"
        f"# {cfg['id']}\n\n{cfg['title']}.\n\n"
        f"Imported with `dynfm datasets import` from {n_runs} run(s) in `{g['root']}` (sha256 of every file in "
        "`config.yaml`). These are a user's own recordings; dynfm knows nothing about the rig beyond the "
        "column map.\n\n"
        f"- states: {', '.join(g['states'])}; actions: {', '.join(g['actions']) or 'none (a zero channel)'}; "
        f"time: `{g['time']}`\n"
        f"- windows of L = {cfg['schema']['L']} samples, stride {g['stride']}; only where every time step is within "
        f"±{g['gap_tolerance']:.0%} of the run's median step; rows with NaN never enter a window\n"
        f"- split by run ({cfg['splits']}), never by window\n"
    )


def run_import(args: argparse.Namespace) -> int:
    """The ``import`` subcommand."""
    if not ID_RE.match(args.id or ""):
        raise DataError(f"--id {args.id!r}: lower-case letters, digits and '-' only (e.g. my-rig-hw)")
    folder = Path(args.folder).expanduser()
    runs = find_runs(folder)
    cmap = column_map(args)
    check_columns(folder, runs, cmap)
    cfg = make_config(args, folder, runs, cmap)
    root = Path(args.into).expanduser() if args.into else user_root()
    target = root / args.id
    _refuse_shadowing(root, args.id, definitions_roots())
    version, changed = _version_for(target, cfg, args.new_version)
    out = {"id": cfg["id"], "version": version, **{k: v for k, v in cfg.items() if k != "id"}}
    if changed:
        atomic_write_text(
            target / "config.yaml",
            "# Written by `dynfm datasets import`; re-run the import to change it (a change is a new version: "
            "--new-version).\n" + yaml.safe_dump(out, sort_keys=False),
        )
        atomic_write_text(target / "README.md", card_text(cfg, len(runs)))
        print(f"wrote {target / 'config.yaml'} ({args.id}@{version}, {len(runs)} runs)")
        if version != "v1":
            print(f"  {args.id}@{version} is a new version: point your protocol files at it to score it")
    else:
        print(f"{args.id}@{version} unchanged ({len(runs)} runs, same checksums and options)")
    if args.no_build:
        return 0
    return _build(root, f"{args.id}@{version}", target / version, args)


def _refuse_shadowing(root: Path, dataset_id: str, roots: list[Any]) -> None:
    """An id defined in another searched folder is refused now: the registry would refuse it later."""
    for r in roots:
        if r.path.resolve() != root.resolve() and (r.path / dataset_id / "config.yaml").exists():
            raise DataError(
                f"--id {dataset_id}: {r.path / dataset_id / 'config.yaml'} ({r.origin}) already defines this id; "
                f"importing it into {root} would define it twice: choose another --id"
            )


def _searched(root: Path) -> bool:
    return any(r.path.resolve() == root.resolve() for r in definitions_roots())


def _build(root: Path, spec: str, publish: Path, args: argparse.Namespace) -> int:
    old = os.environ.get(ENV_DEFINITIONS)
    searched = _searched(root)
    if not searched:  # an --into folder nobody searches yet: search it for this build only
        os.environ[ENV_DEFINITIONS] = os.pathsep.join(p for p in (old, str(root)) if p)
    try:
        m = build_dataset(spec, progress=not args.quiet)
    finally:
        if old is None:
            os.environ.pop(ENV_DEFINITIONS, None)
        else:
            os.environ[ENV_DEFINITIONS] = old
    publish.mkdir(parents=True, exist_ok=True)
    if not (publish / "manifest.json").exists():  # temp + rename: never half a published manifest
        with atomic_path(publish / "manifest.json") as tmp:
            shutil.copyfile(m.path, tmp)
    summary = copy.deepcopy(m.data.get("summary", {}))
    rows = ", ".join(f"{k} {v}" for k, v in summary.get("rows", {}).items())
    counts = ", ".join(f"{k} {v}" for k, v in sorted(summary.get("counts", {}).items()) if v)
    print(f"built {spec}: {rows}\n  counts: {counts}\n  manifest {m.path}")
    if not searched:
        print(f"  {root} is not searched: add it to {ENV_DEFINITIONS} to use {spec} (os.pathsep-separated list)")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("folder", help="folder of runs: one CSV or Parquet file per run (searched recursively)")
    p.add_argument("--id", required=True, help="dataset id (lower-case, '-'), e.g. my-rig-hw")
    p.add_argument("--map", default=None, help="YAML column map: time, states, actions, derive, unwrap, units")
    p.add_argument("--time", default=None, help="time column (s)")
    p.add_argument("--states", default=None, help="state columns in order, comma-separated")
    p.add_argument("--actions", default=None, help="action columns, comma-separated (none: a zero channel)")
    p.add_argument("--derive", action="append", default=None, metavar="NAME=COLUMN",
                   help="a state estimated as the filtered difference of COLUMN (needs --cutoff-hz)")
    p.add_argument("--unwrap", default=None, help="angle columns unwrapped inside each window")
    p.add_argument("--state-names", default=None,
                   help="schema names of the states, comma-separated (default: the column names)")
    p.add_argument("--state-units", default=None, help="units of the states, comma-separated, e.g. m,m/s,rad,rad/s")
    p.add_argument("--action-names", default=None, help="schema names of the actions (default: the column names)")
    p.add_argument("--action-units", default=None, help="units of the actions, comma-separated, e.g. N")
    p.add_argument("--L", type=int, default=64, help="window length in samples (default 64)")
    p.add_argument("--stride", type=int, default=32, help="window stride in samples (default 32)")
    p.add_argument("--skip-rows", type=int, default=0, help="rows skipped at the start of every run")
    p.add_argument("--resample-factor", type=int, default=1, help="keep every k-th sample after an anti-alias filter")
    p.add_argument("--cutoff-hz", type=float, default=None, help="low-pass cut-off for resampling and --derive")
    p.add_argument("--gap-tolerance", type=float, default=0.5, help="a step this far from the median is a gap")
    p.add_argument("--split-by", choices=["run", "folder", "test"], default="run",
                   help="run: seeded permutation of runs; folder: sub-folders train/, val/, test/; "
                        "test: every run is a test run (a rig you only evaluate on, e.g. with a transfer protocol)")
    p.add_argument("--val-runs", type=int, default=None, help="validation runs (default 10%%)")
    p.add_argument("--test-runs", type=int, default=None, help="test runs (default 10%%)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run permutation and fraction subsets")
    p.add_argument("--title", default=None, help="one-line description for the card")
    p.add_argument("--into", default=None,
                   help="definitions folder (default: $DYNFM_HOME/definitions, always searched)")
    p.add_argument("--new-version", action="store_true",
                   help="the id exists with other files or options: define its next version (v1 -> v2) instead "
                        "of refusing")
    p.add_argument("--no-build", action="store_true", help="write the definition only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def register_import(sub: argparse._SubParsersAction) -> None:
    """Add ``import`` to ``dynfm datasets`` (called by `dynfm.data.cli`)."""
    text = "turn a folder of your own CSV/Parquet recordings into a versioned dataset"
    p = sub.add_parser("import", help=text, description=text)
    add_arguments(p)
    p.set_defaults(func=run_import)
