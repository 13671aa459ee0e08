"""``dynfm datasets …``: list, build, get, verify, info, export (and ``import``, from `importer`)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from dynfm.data import cache
from dynfm.data.api import open_manifest
from dynfm.data.build import build_dataset
from dynfm.data.importer import register_import
from dynfm.data.manifest import Manifest
from dynfm.data.registry import definitions_roots, list_datasets, origin_of, resolve, user_root


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("dataset", metavar="ID", help="dataset id, NAME or NAME@vN (e.g. cartpole-random-pink@v1)")
    p.add_argument("--preset", default=None, help="a smaller variant defined in the config (e.g. small)")


def cmd_list(args: argparse.Namespace) -> int:
    """Every definition of every searched folder, with where it comes from (built-in, $DYNFM_DATASETS, user)."""
    rows = []
    for d in list_datasets():
        built = [p.name for p in (cache.home() / "datasets" / d.id).glob("v*") if (p / "manifest.json").exists()]
        rows.append(
            (
                d.spec,
                d.config.get("source", ""),
                ",".join(d.presets) or "-",
                ",".join(sorted(built)) or "-",
                origin_of(d),
                d.config.get("title", ""),
            )
        )
    head = ("id", "source", "presets", "built", "from", "title")
    w = [max(len(r[i]) for r in [*rows, head]) for i in range(5)]
    for r in [head, *rows]:
        print("  ".join(f"{r[i]:<{w[i]}}" for i in range(5)) + f"  {r[5]}")
    print("\ndefinitions folders (searched together; an id may appear in one only):")
    roots = definitions_roots()
    for r in roots:
        print(f"  {r.origin:<15} {r.path}")
    if not any(r.origin == "user" for r in roots):
        print(f"  {'user':<15} {user_root()} (not created yet: `dynfm datasets import` writes here by default)")
    return 0


def _summary(manifest) -> str:
    s = manifest.data.get("summary", {})
    rows = ", ".join(f"{k} {v}" for k, v in s.get("rows", {}).items())
    counts = ", ".join(f"{k} {v}" for k, v in sorted(s.get("counts", {}).items()))
    return (
        f"{manifest.spec}{'+' + manifest.data['preset'] if manifest.data.get('preset') else ''}: {rows}"
        + (f"\n  build counts: {counts}" if counts else "")
        + f"\n  manifest {manifest.path} (sha256 {manifest.sha256})"
    )


def cmd_build(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    m = build_dataset(
        args.dataset,
        preset=args.preset,
        workers=args.workers,
        engine=args.engine,
        mirror=args.mirror,
        force=args.force,
        progress=not args.quiet,
    )
    print(_summary(m) + f"\n  {time.perf_counter() - t0:.1f} s")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    d = resolve(args.dataset)
    m = Manifest.load(cache.dataset_dir(d.id, d.version, args.preset) / "manifest.json")
    problems = m.verify()
    if not args.preset and d.published_manifest.exists():
        pub = Manifest.load(d.published_manifest)
        if pub.sha256 != m.sha256:
            problems.append(
                f"{m.path}: sha256 {m.sha256} differs from the published {d.published_manifest} ({pub.sha256})"
            )
    for p in problems:
        print(f"FAIL {p}")
    if not problems:
        print(f"ok {m.spec}: {len(m.data['files'])} files verified (manifest sha256 {m.sha256})")
    return 1 if problems else 0


def cmd_info(args: argparse.Namespace) -> int:
    d = resolve(args.dataset)
    path = cache.dataset_dir(d.id, d.version, args.preset) / "manifest.json"
    if not path.exists() and not args.preset and d.published_manifest.exists():
        path = d.published_manifest
    info = {
        "id": d.spec,
        "title": d.config.get("title"),
        "source": d.config.get("source"),
        "schema": d.config.get("schema"),
        "splits": d.config.get("splits"),
        "presets": d.presets,
    }
    if path.exists():
        m = Manifest.load(path)
        info.update(
            manifest=str(path),
            manifest_sha256=m.sha256,
            summary=m.data.get("summary"),
            stats=m.data.get("stats"),
            fractions={
                k: ("all" if v == "train" else f"{len(v)} repeats x {len(v[0])} ids")
                for k, v in (m.data.get("fractions") or {}).items()
            },
        )
    else:
        info["built"] = False
    print(json.dumps(info, indent=2))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from dynfm.data.hdf5 import export_hdf5  # h5py: only `datasets export` needs it (kept off CLI start-up)

    if args.format != "hdf5":
        raise ValueError(f"unknown export format {args.format!r}: only hdf5 (Parquet is the canonical format)")
    m = open_manifest(args.dataset, preset=args.preset)
    out = Path(args.output) if args.output else m.folder / f"{m.data['dataset_id']}-{m.data['version']}.h5"
    export_hdf5(m, out, splits=args.split)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return 0


def cmd_get(args: argparse.Namespace) -> int:
    """Fetch upstream files (recordings) and build; for generated datasets this is `build`."""
    m = build_dataset(args.dataset, preset=args.preset, mirror=args.mirror, progress=not args.quiet)
    print(_summary(m))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "list",
        help="the registered datasets, where each definition comes from, and what is built in the cache",
    )
    p.set_defaults(func=cmd_list)

    for name, fn, text in (
        ("build", cmd_build, "build a dataset into the cache ($DYNFM_HOME), resuming a killed build"),
        ("get", cmd_get, "fetch a dataset's upstream files (mirror or download, sha256-checked) and build it"),
    ):
        p = sub.add_parser(name, help=text, description=text)
        _add_common(p)
        p.add_argument("--mirror", default=None, help="local mirror laid out by URL (default: $DYNFM_MIRROR)")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        if name == "build":
            p.add_argument("--workers", type=int, default=1, help="local processes (default 1)")
            p.add_argument(
                "--engine",
                choices=["local", "ray"],
                default="local",
                help="ray: run shards on Ray (pip install 'dynfm[distributed]'; RAY_ADDRESS for a cluster)",
            )
            p.add_argument("--force", action="store_true", help="rebuild even if a manifest exists")
        p.set_defaults(func=fn)

    p = sub.add_parser("verify", help="check every file of a built dataset against its manifest")
    _add_common(p)
    p.set_defaults(func=cmd_verify)
    p = sub.add_parser("info", help="schema, splits, counts and stats of a dataset")
    _add_common(p)
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("export", help="export a built dataset to HDF5")
    _add_common(p)
    p.add_argument("--format", default="hdf5", help="hdf5")
    p.add_argument("--output", "-o", default=None, help="output file (default: in the dataset folder)")
    p.add_argument("--split", action="append", default=None, help="split(s) to export (default: all)")
    p.set_defaults(func=cmd_export)
    register_import(sub)  # the import command lives with the recordings builders (dynfm.data.importer)
