"""``manifest.json``: what a dataset version is, byte for byte.

The manifest names every data file with its sha256, size and row count, the explicit trajectory
ids of each split, the training subsets of the data-fraction protocol, the training-pool
statistics, the resolved generator config and, for recordings, the upstream files. Paths are
relative and may not leave the dataset folder. Its own sha256 identifies the dataset in every
results record, so it holds nothing that changes between two builds of the same version (no
timestamps, no host names).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from dynfm.data.trajectory import DataError
from dynfm.fileio import atomic_write_text, sha256_bytes, sha256_file

MANIFEST = "manifest.json"
REQUIRED = ("dataset_id", "version", "dynfm_version", "generator", "schema", "files", "splits", "stats")


def dumps(obj: Any, indent: int = 0) -> str:
    """Deterministic JSON: dicts one key a line, lists of scalars on one line (id lists stay compact)."""
    pad = " " * (indent + 1)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        items = [f"{pad}{json.dumps(str(k))}: {dumps(v, indent + 1)}" for k, v in sorted(obj.items())]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    if isinstance(obj, (list, tuple)) and any(isinstance(v, (dict, list, tuple)) for v in obj):
        items = [f"{pad}{dumps(v, indent + 1)}" for v in obj]
        return "[\n" + ",\n".join(items) + "\n" + " " * indent + "]"
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def safe_relative(folder: Path, rel: str, where: str) -> Path:
    """``folder / rel``, refusing absolute paths and paths that leave ``folder``."""
    p = PurePosixPath(rel)
    if p.is_absolute() or ".." in p.parts or not rel:
        raise DataError(f"{where}: path {rel!r} leaves the dataset folder (must be relative, without '..')")
    full = (folder / Path(*p.parts)).resolve()
    if not full.is_relative_to(folder.resolve()):
        raise DataError(f"{where}: path {rel!r} resolves outside the dataset folder")
    return full


@dataclass
class Manifest:
    data: dict[str, Any]
    path: Path | None = None
    sha256: str = ""
    _checked: set[str] = field(default_factory=set)

    # -------------------------------------------------------------- io
    @classmethod
    def load(cls, path: Path) -> Manifest:
        path = Path(path)
        if path.is_dir():
            path = path / MANIFEST
        try:
            raw = path.read_bytes()
        except FileNotFoundError as exc:
            msg = f"{path}: manifest not found (build the dataset with `dynfm datasets build`)"
            raise FileNotFoundError(msg) from exc
        try:
            data = json.loads(raw)
        except json.JSONDecodeError as exc:
            raise DataError(f"{path}: manifest is not valid JSON ({exc})") from exc
        missing = [k for k in REQUIRED if k not in data]
        if missing:
            raise DataError(f"{path}: manifest lacks field(s) {missing}")
        m = cls(data=data, path=path, sha256=sha256_bytes(raw))
        for i, f in enumerate(data["files"]):
            safe_relative(path.parent, f.get("path", ""), f"{path}: files[{i}].path")
        return m

    def save(self, path: Path) -> None:
        text = dumps(self.data) + "\n"
        atomic_write_text(Path(path), text)
        self.path = Path(path)
        self.sha256 = sha256_bytes(text.encode())

    # -------------------------------------------------------------- accessors
    @property
    def folder(self) -> Path:
        assert self.path is not None
        return self.path.parent

    @property
    def spec(self) -> str:
        return f"{self.data['dataset_id']}@{self.data['version']}"

    def files_of(self, split: str) -> list[dict[str, Any]]:
        files = [f for f in self.data["files"] if f.get("split") == split]
        if not files and split not in self.data["splits"]:
            raise KeyError(f"{self.spec}: no split {split!r}; available: {sorted(self.data['splits'])}")
        return files

    def split_ids(self, split: str) -> list[int]:
        if split not in self.data["splits"]:
            raise KeyError(f"{self.spec}: no split {split!r}; available: {sorted(self.data['splits'])}")
        return expand_ids(self.data["splits"][split], f"{self.path}: splits.{split}")

    def fraction_ids(self, fraction: float, repeat: int) -> list[int]:
        """Training ids of (fraction, repeat); the string "train" stands for the whole pool."""
        fr = self.data.get("fractions") or {}
        key = fraction_key(fraction)
        if key not in fr:
            raise KeyError(f"{self.spec}: no fraction {fraction} in the manifest; available: {sorted(fr)}")
        entry = fr[key]
        if entry == "train":
            return self.split_ids("train")
        if not 0 <= repeat < len(entry):
            raise KeyError(f"{self.spec}: fraction {key} has repeats 0..{len(entry) - 1}, asked for {repeat}")
        return entry[repeat]

    # -------------------------------------------------------------- checks
    def repair_hint(self) -> str:
        """The command that rebuilds this dataset's damaged or missing files (`build_dataset` checks them)."""
        preset = self.data.get("preset")
        return f"repair with `dynfm datasets build {self.spec}{f' --preset {preset}' if preset else ''}`"

    def verify_file(self, entry: dict[str, Any]) -> Path:
        """Check one file's size and sha256 against the manifest before it is used."""
        where = f"{self.path}"
        full = safe_relative(self.folder, entry["path"], where)
        if entry["path"] in self._checked:
            return full
        if not full.exists():
            raise DataError(f"{full}: listed in {where} but missing; {self.repair_hint()}")
        size = full.stat().st_size
        if size != entry["bytes"]:
            raise DataError(
                f"{full}: size {size} bytes differs from the manifest's {entry['bytes']} (truncated?); "
                f"{self.repair_hint()}"
            )
        digest = sha256_file(full)
        if digest != entry["sha256"]:
            raise DataError(
                f"{full}: sha256 {digest} differs from the manifest's {entry['sha256']}; not used; {self.repair_hint()}"
            )
        self._checked.add(entry["path"])
        return full

    def verify(self) -> list[str]:
        """Every file, every id; returns a list of problems (empty when the dataset is intact)."""
        problems = []
        for entry in self.data["files"]:
            try:
                self.verify_file(entry)
            except DataError as exc:
                problems.append(str(exc))
        rows = {}
        for entry in self.data["files"]:
            rows[entry.get("split")] = rows.get(entry.get("split"), 0) + int(entry["rows"])
        for split in self.data["splits"]:
            ids = self.split_ids(split)
            if rows.get(split, 0) != len(ids):
                problems.append(
                    f"{self.path}: split {split!r} lists {len(ids)} ids but its files hold {rows.get(split, 0)} rows"
                )
        return problems


def compact_ids(ids: list[int]) -> list[int] | dict[str, list[list[int]]]:
    """Ids as given, or as ``{"ranges": [[start, stop], ...]}`` (half-open) when that is shorter.

    Splits of generated corpora are contiguous id ranges: a million ids become one pair instead
    of eight megabytes of JSON, and stay just as explicit.
    """
    if not ids:
        return []
    ranges: list[list[int]] = []
    start = prev = int(ids[0])
    for i in ids[1:]:
        i = int(i)
        if i != prev + 1:
            ranges.append([start, prev + 1])
            start = i
        prev = i
    ranges.append([start, prev + 1])
    return {"ranges": ranges} if 2 * len(ranges) < len(ids) else [int(i) for i in ids]


def expand_ids(value: Any, where: str) -> list[int]:
    """Inverse of `compact_ids`; refuses anything else, naming the field."""
    if isinstance(value, list):
        return value
    if isinstance(value, dict) and isinstance(value.get("ranges"), list):
        out: list[int] = []
        for r in value["ranges"]:
            if not (isinstance(r, list) and len(r) == 2 and all(isinstance(v, int) for v in r) and r[0] <= r[1]):
                raise DataError(f"{where}: each range must be [start, stop] with start <= stop, got {r!r}")
            out.extend(range(r[0], r[1]))
        return out
    kind = type(value).__name__
    raise DataError(f"{where}: expected a list of ids or {{'ranges': [[start, stop], ...]}}, got {kind}")


def fraction_key(fraction: float) -> str:
    return repr(float(fraction))
