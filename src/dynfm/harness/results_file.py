"""The results file and its lock: ``<results-dir>/<model>/results.jsonl`` and ``.lock``.

Why it is written the way it is:

* **One writer, whole lines.** Only the runner's parent process writes. Each record is one
  ``os.write`` of a complete line to a file opened with ``O_APPEND``, followed by ``fsync``: a
  kill leaves at most one cut last line, which the next run truncates (`ResultsFile.repair`; the
  fragment is kept in ``results.jsonl.cut``) before resuming. Runs already recorded — same
  `run_key` — are skipped.
* **A lock, not interleaving.** A lock file (``.lock``, an OS-level ``flock`` released when the
  process dies) makes a second runner on the same folder refuse (`RunnerLocked`) instead of
  interleaving its lines with the first one's (`FolderLock`).

It is its own module because the leaderboard reads and validates these files too, without running
anything. `load_results` reads one results folder, a folder of them, or a single file into one
pandas DataFrame — a row per run, a column per record field — for analysts who want the raw runs
rather than the leaderboard's tables.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from dynfm.fileio import atomic_path, fsync_dir

RESULTS_FILE = "results.jsonl"
LOCK_FILE = ".lock"


class RunnerLocked(RuntimeError):
    """Another runner holds the results folder."""


class ResultsFile:
    """``results.jsonl``: appended one complete, fsynced line at a time; repaired on open."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def repair(self) -> int:
        """Cut a last line that has no newline (a killed write); returns the bytes removed.

        The fragment is appended to ``results.jsonl.cut`` for inspection, never silently lost.
        Every complete line stays byte-for-byte as it was.
        """
        if not self.path.exists():
            return 0
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return 0
        keep = data.rfind(b"\n") + 1
        with open(self.path.with_name(self.path.name + ".cut"), "ab") as fh:
            fh.write(data[keep:] + b"\n")
            fh.flush()
            os.fsync(fh.fileno())
        with open(self.path, "r+b") as fh:
            fh.truncate(keep)
            fh.flush()
            os.fsync(fh.fileno())
        return len(data) - keep

    def read(self) -> list[dict[str, Any]]:
        """All records; a complete line that is not JSON is an error naming its line number."""
        if not self.path.exists():
            return []
        out = []
        with open(self.path, encoding="utf-8") as fh:
            for i, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                if not line.endswith("\n"):
                    raise ValueError(
                        f"{self.path}: line {i} is cut (no newline); a rerun of `dynfm bench run` repairs it"
                    )
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise ValueError(f"{self.path}: line {i} is not valid JSON ({exc.msg})") from exc
                if not isinstance(rec, dict):
                    raise ValueError(f"{self.path}: line {i} is not a JSON object")
                out.append(rec)
        return out

    def append(self, record: dict[str, Any]) -> None:
        """One ``write`` of one whole line with ``O_APPEND``, then ``fsync``: no torn records."""
        line = (json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n").encode("utf-8")
        new = not self.path.exists()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            view = memoryview(line)
            while view:
                n = os.write(fd, view)
                view = view[n:]
            os.fsync(fd)
        finally:
            os.close(fd)
        if new:
            fsync_dir(self.path.parent)

    def rewrite(self, records: Iterable[dict[str, Any]]) -> None:
        """Replace the file atomically (temp + rename): used to drop failed runs for a retry."""
        with atomic_path(self.path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
            for r in records:
                fh.write(json.dumps(r, allow_nan=False, separators=(",", ":")) + "\n")


def run_key(rec: dict[str, Any]) -> tuple:
    """What makes a run unique within a submission."""
    return (
        rec.get("protocol"),
        rec.get("model"),
        rec.get("dataset"),
        rec.get("preset"),
        round(float(rec.get("fraction", -1)), 6),
        int(rec.get("repeat", -1)),
    )


class FolderLock:
    """An exclusive, non-blocking lock on a results folder.

    POSIX: ``flock`` on ``<folder>/.lock`` (released by the kernel if the process dies), holding
    the owner's pid; the file is removed on release so that it never lingers in a checkout. After
    locking, the path is checked to still name the locked file — a runner that opened the file
    just before its previous owner removed it would otherwise hold a lock on a ghost. Elsewhere:
    `filelock`.
    """

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / LOCK_FILE
        self._fd: int | None = None
        self._fallback: Any = None

    def _refuse(self) -> RunnerLocked:
        owner = ""
        try:
            pid = self.path.read_text().strip()
            owner = f" by process {pid}" if pid else ""
        except OSError:
            pass
        return RunnerLocked(
            f"{self.path.parent}: another `dynfm bench run` is writing this results folder "
            f"(lock {self.path} is held{owner}); wait for it to finish or use another --results-dir"
        )

    def __enter__(self) -> FolderLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            import filelock

            self._fallback = filelock.FileLock(str(self.path), timeout=0)
            try:
                self._fallback.acquire()
            except filelock.Timeout:
                raise self._refuse() from None
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise self._refuse() from None
        try:
            same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            raise self._refuse()
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fallback is not None:  # pragma: no cover - Windows
            self._fallback.release()
            return
        if self._fd is not None:
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass
            os.close(self._fd)  # closing the last descriptor releases the flock
            self._fd = None


def load_results(path: str | Path):  # -> pandas.DataFrame
    """Every record under ``path`` as one DataFrame: a row per run, a column per record field.

    ``path`` is a ``results.jsonl``, a results folder (``leaderboard/results/<name>``) or a folder of
    them (``leaderboard/results``). Every field of every record is a column (a field some records
    lack, such as ``train_dataset`` outside transfer protocols, is NaN/None there); nested fields
    (``mse_per_step``, ``fit``, ``example``) stay Python objects in their cell. Two columns are
    added: ``submission`` (the folder's name) and ``line`` (the record's line in its file), so a
    row can be traced back. A cut last line is skipped, as the runner would repair it; a complete
    line that is not JSON is an error naming the file and line."""
    import pandas as pd

    path = Path(path)
    if path.is_file():
        files = [path]
    elif (path / RESULTS_FILE).exists():
        files = [path / RESULTS_FILE]
    elif path.is_dir():
        files = sorted(p / RESULTS_FILE for p in path.iterdir() if (p / RESULTS_FILE).exists())
    else:
        raise FileNotFoundError(f"{path}: no such results file or folder")
    rows: list[dict[str, Any]] = []
    for f in files:
        text = f.read_text(encoding="utf-8")
        complete = text if text.endswith("\n") or not text else text[: text.rfind("\n") + 1]
        for i, line in enumerate(complete.splitlines(), 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{f}: line {i} is not valid JSON ({exc.msg})") from exc
            if not isinstance(rec, dict):
                raise ValueError(f"{f}: line {i} is not a JSON object")
            rows.append({"submission": f.parent.name, "line": i, **rec})
    return pd.DataFrame(rows)
