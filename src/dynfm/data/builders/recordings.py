"""Builder ``recordings``: real logs (CSV or Parquet runs) → windows of L steps, split by run.

Every recorded dataset (the three public rigs and a user's own, via ``dynfm datasets import``)
goes through the same processing, so that "how a window was cut" has one answer:

1. **Read** a run (CSV with optional leading ``#`` comment lines and a header, or Parquet).
   A missing column, a non-monotonic time column or an unparseable line *refuses the file*
   (``on_bad_file: refuse``, the default: a warning names the file and line, the run gives no
   windows, and ``refused_*`` counters record it) or aborts the build (``on_bad_file: error``).
2. **Skip** the first ``skip_rows`` rows (start-up transients).
3. **Breaks**: a row with a NaN in a used column, and a time step outside
   ``[1 - gap_tolerance, 1 + gap_tolerance] ×`` the run's median step, break the run. Filters and
   differences run per unbroken segment, and a window that would contain a break is refused
   (``windows_refused_gap``, ``windows_refused_nan``): a window always has regular steps.
4. **Unwrap** the angle columns named in ``unwrap`` per segment; each window is then shifted by
   a multiple of 2π so that it starts in [-π, π): angles are continuous inside a window.
5. **Velocities** named in ``derive`` are estimated by a *filtered difference*: a zero-phase
   Butterworth low-pass (``sosfiltfilt``, order ``order``, cut-off ``cutoff_hz``) of the angle,
   then a central difference (``numpy.gradient``). Zero-phase means no lag between a state and
   its velocity.
6. **Resample** (optional, an integer ``factor``): every state goes through the same zero-phase
   anti-alias low-pass, then every ``factor``-th sample is kept; each action is the mean over
   the ``factor`` raw samples of its interval (the average input applied between two kept
   samples, consistent with ``x[k+1] = f(x[k], u[k])``).
7. **Windows** of ``L`` rows with ``stride``, on a grid from the first kept row; ``dt`` of a
   window is the mean time step inside it; ``source_file`` and ``start_index`` (0-based data row
   of the window's first sample in the raw file) say exactly where it came from.

Splits are decided in ``plan`` from the run list, never per window, so no run straddles
splits: ``by: folder`` (upstream Train/Validate/Test folders), ``by: run`` (a seeded permutation
with ``val_runs`` / ``test_runs``) or ``by: file`` (explicit lists). Extra named splits such as
``fewshot-train`` / ``fewshot-test`` are planned as their own shards over the runs they name.

Files come from ``upstream`` (``url`` + ``sha256``, fetched via the mirror or a download) or, for
imports, from a local ``generator.root`` with ``files: [{path, sha256}]``, checked the same way.

Reading is in `recordings_read`, the processing of a run (steps 2–7) in `recordings_process`;
this module lists the files, assigns runs to splits and builds the shards.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from dynfm.data.builders import SPLITS, BuildContext, ShardData, ShardSpec, register_builder
from dynfm.data.builders.recordings_process import Processing, empty_counts, process_table
from dynfm.data.builders.recordings_read import RefusedFile, read_run
from dynfm.data.download import ChecksumError
from dynfm.data.trajectory import DataError
from dynfm.fileio import sha256_file

log = logging.getLogger("dynfm.data.recordings")


# ----------------------------------------------------------------------------- files and splits
def file_entries(cfg: dict[str, Any]) -> list[dict[str, Any]]:
    """The runs of a dataset: ``upstream`` entries (url, sha256, path) or local ``generator.files``."""
    gen = cfg.get("generator") or {}
    if gen.get("files") is not None:
        root = gen.get("root")
        if not isinstance(root, str):
            raise DataError("config generator.root: the folder of the imported files is required with generator.files")
        entries = gen["files"]
        where = "generator.files"
    else:
        entries = cfg.get("upstream")
        where = "upstream"
    if not isinstance(entries, list) or not entries:
        raise DataError(f"config {where}: a non-empty list of {{path, sha256{', url' if where == 'upstream' else ''}}}")
    out = []
    seen = set()
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("path"), str) or not isinstance(e.get("sha256"), str):
            raise DataError(f"config {where}[{i}]: needs 'path' and 'sha256', got {e!r}")
        if where == "upstream" and not isinstance(e.get("url"), str):
            raise DataError(f"config upstream[{i}] ({e['path']}): needs 'url'")
        if e["path"] in seen:
            raise DataError(f"config {where}[{i}]: duplicate path {e['path']!r}")
        seen.add(e["path"])
        out.append(dict(e))
    return out


def _is_run(entry: dict[str, Any]) -> bool:
    return Path(entry["path"]).suffix.lower() in (".csv", ".parquet", ".pq")


def assign_splits(cfg: dict[str, Any], runs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Runs per split (train/val/test plus extra named splits), decided from the run list alone."""
    sp = cfg.get("splits") or {}
    by = sp.get("by", "run")
    paths = [r["path"] for r in runs]
    out: dict[str, list[dict[str, Any]]] = {}
    if by == "folder":
        folders = sp.get("folders") or {"train": "Train", "val": "Validate", "test": "Test"}
        for split, folder in folders.items():
            if split not in SPLITS:
                raise DataError(f"config splits.folders: unknown split {split!r}; known: {list(SPLITS)}")
            out[split] = [r for r in runs if Path(r["path"]).parts[0] == folder]
        used = sum(len(v) for v in out.values())
        if used != len(runs):
            stray = [p for p in paths if Path(p).parts[0] not in set(folders.values())][:3]
            raise DataError(f"config splits.folders: {len(runs) - used} run(s) in no split folder, e.g. {stray}")
    elif by == "run":
        n_val, n_test = sp.get("val_runs", 0), sp.get("test_runs", 0)
        for key, v in (("val_runs", n_val), ("test_runs", n_test)):
            if not isinstance(v, int) or v < 0:
                raise DataError(f"config splits.{key}: a non-negative integer, got {v!r}")
        if n_val + n_test >= len(runs):
            raise DataError(
                f"config splits: val_runs + test_runs = {n_val + n_test} leaves no training run of {len(runs)}"
            )
        order = np.random.default_rng([int(cfg.get("seed", 0)), 7]).permutation(len(runs))
        srt = sorted(range(len(runs)), key=lambda i: paths[i])  # independent of the listing order
        perm = [srt[i] for i in order]
        out["test"] = sorted((runs[i] for i in perm[:n_test]), key=lambda r: r["path"])
        out["val"] = sorted((runs[i] for i in perm[n_test : n_test + n_val]), key=lambda r: r["path"])
        out["train"] = sorted((runs[i] for i in perm[n_test + n_val :]), key=lambda r: r["path"])
    elif by == "file":
        by_path = {r["path"]: r for r in runs}
        for split in SPLITS:
            names = sp.get(split, [])
            if names == "all":
                names = paths
            unknown = [p for p in names if p not in by_path]
            if unknown:
                raise DataError(f"config splits.{split}: unknown run(s) {unknown[:3]}")
            if names:
                out[split] = [by_path[p] for p in names]
        seen: dict[str, str] = {}
        for split, rs in out.items():
            for r in rs:
                if r["path"] in seen:
                    raise DataError(f"config splits: run {r['path']!r} is in both {seen[r['path']]} and {split}")
                seen[r["path"]] = split
    else:
        raise DataError(f"config splits.by: 'folder', 'run' or 'file', got {by!r}")
    extra = sp.get("extra") or {}
    if not isinstance(extra, dict):
        raise DataError("config splits.extra: a mapping {split_name: [run paths]}")
    by_path = {r["path"]: r for r in runs}
    for name, names in extra.items():
        if name in SPLITS:
            raise DataError(f"config splits.extra: {name!r} is a standard split")
        unknown = [p for p in names if p not in by_path]
        if unknown:
            raise DataError(f"config splits.extra.{name}: unknown run(s) {unknown[:3]}")
        out[name] = [by_path[p] for p in names]
    return {k: v for k, v in out.items() if v}


def plan_recordings(cfg: dict[str, Any]) -> list[ShardSpec]:
    """Shards of ``runs_per_shard`` runs per split; the runs travel in the payload."""
    Processing.from_config(cfg)
    runs = [e for e in file_entries(cfg) if _is_run(e)]
    per = cfg.get("runs_per_shard", 100)
    if not isinstance(per, int) or per < 1:
        raise DataError(f"config runs_per_shard: a positive integer, got {per!r}")
    assigned = assign_splits(cfg, runs)
    cap = cfg.get("max_runs_per_split")  # presets: a small, fixed subset of runs per split
    if cap is not None:
        if not isinstance(cap, int) or cap < 1:
            raise DataError(f"config max_runs_per_split: a positive integer, got {cap!r}")
        assigned = {k: v[:cap] for k, v in assigned.items()}
    order = [s for s in SPLITS if s in assigned] + [s for s in assigned if s not in SPLITS]
    specs = []
    for split in order:
        rs = assigned[split]
        for index, a in enumerate(range(0, len(rs), per)):
            specs.append(ShardSpec(split=split, index=index, seed=0, payload={"files": rs[a : a + per]}))
    return specs


def _local_file(cfg: dict[str, Any], entry: dict[str, Any], ctx: BuildContext) -> Path:
    """The verified local copy of one run (upstream via ctx.fetch, import via its root)."""
    if "url" in entry:
        return ctx.fetch(entry["url"], entry["sha256"])
    root = Path((cfg.get("generator") or {})["root"]).expanduser()
    path = (root / entry["path"]).resolve()
    if root.resolve() not in path.parents:
        raise DataError(f"config generator.files: {entry['path']!r} leaves the import folder {root}")
    if not path.is_file():
        raise DataError(f"{path}: file listed in the dataset definition is missing")
    actual = sha256_file(path)
    if actual != entry["sha256"].lower():
        raise ChecksumError(
            f"checksum mismatch for {path}: expected sha256 {entry['sha256']}, got {actual}; the file is not used "
            "(a changed recording is a new dataset version: re-run `dynfm datasets import`)"
        )
    return path


def build_recordings_shard(cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
    """Windows of every run in the shard, in run order; refused runs are counted, never half used."""
    proc = Processing.from_config(cfg)
    counts = empty_counts()
    xs, us, dts, starts, sources = [], [], [], [], []
    for entry in spec.payload["files"]:
        counts["files"] += 1
        path = _local_file(cfg, entry, ctx)
        try:
            res = process_table(read_run(path, entry["path"], proc.fmt), proc)
        except RefusedFile as exc:
            if proc.on_bad_file == "error":
                raise
            log.warning("refused %s", exc)
            counts["refused_files"] += 1
            counts[exc.reason] += 1
            continue
        counts["files_used"] += 1
        for k, v in res.counts.items():
            counts[k] += v
        xs.append(res.x)
        us.append(res.u)
        dts.append(res.dt)
        starts.append(res.start)
        sources += [entry["path"]] * len(res.x)
        if ctx.progress is not None:
            ctx.progress(1)
    L, dx, du = proc.length, len(proc.states), max(1, len(proc.actions))
    x = np.concatenate(xs) if xs else np.zeros((0, L, dx), np.float32)
    u = np.concatenate(us) if us else np.zeros((0, L, du), np.float32)
    base = {"kind": "recording", **proc.params}
    params = [json.dumps({**base, "source_file": s}, sort_keys=True) for s in sources]
    if spec.split not in SPLITS:
        # An extra split re-uses runs of a standard split: count its windows under its own name,
        # so the build summary's totals are not doubled.
        counts = {f"{spec.split.replace('-', '_')}_windows": counts["windows"]}
    return ShardData(
        x=x, u=u, dt=np.concatenate(dts) if dts else np.zeros(0, np.float32), params=params,
        columns={"source_file": sources, "start_index": np.concatenate(starts) if starts else np.zeros(0, np.int64)},
        counts=counts,
    )


@register_builder("recordings")
class RecordingsBuilder:
    """Generic recordings: the column map and processing come from the config's generator section.

    A rig's builder subclasses this and overrides `resolve` to fill in its defaults and split rule.
    """

    def resolve(self, cfg: dict[str, Any]) -> dict[str, Any]:
        return cfg

    def plan(self, cfg: dict[str, Any], ctx: BuildContext) -> list[ShardSpec]:
        return plan_recordings(self.resolve(cfg))

    def build_shard(self, cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
        return build_recordings_shard(self.resolve(cfg), spec, ctx)
