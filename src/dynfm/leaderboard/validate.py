"""``dynfm leaderboard validate DIR``: is a results folder fit to be ranked?

A leaderboard is only as good as its weakest row, so a submission is refused — with every
reason, each naming the file, line and field — unless:

* ``submission.yaml`` is well formed (`dynfm.harness.submission`);
* every line of ``results.jsonl`` is a complete JSON record with the fields and types of
  DESIGN.md "Results", its ``model`` is the submission's name, and no number is NaN or inf;
* no run appears twice;
* all runs of a protocol used the same pretrained weights (field ``checkpoint_sha256``, where the
  model has a checkpoint);
* every run of the protocol's matrix is there (full coverage), none failed, none extra, and the
  protocol file still hashes to the ``protocol_sha256`` of the records;
* each record's ``dataset_sha256`` equals the sha256 of the dataset's current manifest — results
  computed on an older build of a dataset are refused, naming both hashes;
* the records were written by a compatible dynfm (same major version; for 0.x the same minor)
  that is not newer than this one;
* the leakage flag is false (a model that saw evaluation data may only be a ``reference``), and
  a zero-shot model was not pretrained on an evaluated dataset.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dynfm import __version__
from dynfm.harness import runner
from dynfm.harness.protocol import Protocol, load_protocol
from dynfm.harness.results_file import RESULTS_FILE, ResultsFile, run_key
from dynfm.harness.runner import STATUSES
from dynfm.harness.submission import FILENAME as SUBMISSION_FILE
from dynfm.harness.submission import Submission, SubmissionError, load_submission

NUM = (int, float)
# field -> (accepted types, may be null)
SCHEMA: dict[str, tuple[tuple[type, ...], bool]] = {
    "model": ((str,), False),
    "dataset": ((str,), False),
    "preset": ((str,), True),
    "dataset_sha256": ((str,), False),
    "protocol": ((str,), False),
    "protocol_sha256": ((str,), False),
    "fraction": (NUM, False),
    "repeat": ((int,), False),
    "seed": ((int,), False),
    "c": ((int,), False),
    "m": ((int,), False),
    "mse": (NUM, True),
    "nmse": (NUM, True),
    "mse_per_step": ((list,), True),
    "fit_seconds": (NUM, True),
    "predict_seconds": (NUM, True),
    "n_params": ((int,), True),
    "status": ((str,), False),
    "dynfm_version": ((str,), False),
    "host": ((str,), False),
}
MAX_LISTED = 5


@dataclass
class Report:
    """The verdict on one results folder."""

    folder: Path
    submission: Submission | None = None
    records: list[dict[str, Any]] = field(default_factory=list)
    protocols: dict[str, Protocol] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.errors

    def __str__(self) -> str:
        if self.ok:
            protos = ", ".join(sorted(self.protocols)) or "no protocol"
            return f"{self.folder}: valid ({len(self.records)} runs; protocol {protos})"
        lines = [f"{self.folder}: refused ({len(self.errors)} problem{'s' if len(self.errors) > 1 else ''})"]
        lines += [f"  - {e}" for e in self.errors]
        return "\n".join(lines)


def _finite(v: Any) -> bool:
    return isinstance(v, bool) or not isinstance(v, float) or math.isfinite(v)


def _walk_numbers(obj: Any):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _walk_numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _walk_numbers(v)
    elif isinstance(obj, float):
        yield obj


def _version_tuple(v: str) -> tuple[int, ...]:
    parts = []
    for p in v.split("."):
        num = "".join(ch for ch in p if ch.isdigit())
        parts.append(int(num) if num else 0)
    return tuple(parts + [0] * (3 - len(parts)))[:3]


def version_compatible(recorded: str, current: str = __version__) -> str | None:
    """None when results of dynfm ``recorded`` may be ranked by dynfm ``current``, else why not."""
    r, c = _version_tuple(recorded), _version_tuple(current)
    if r[0] != c[0] or (c[0] == 0 and r[1] != c[1]):
        return f"written by dynfm {recorded}, which is not compatible with dynfm {current} (scores may differ)"
    if r > c:
        return f"written by dynfm {recorded}, newer than this dynfm {current}: upgrade dynfm to validate"
    return None


def check_record(rec: dict[str, Any], line: int, where: str, sub_name: str | None) -> list[str]:
    """Schema of one record; every problem names the line and the field."""
    errs = []
    at = f"{where}: line {line}"
    for fld, (types, nullable) in SCHEMA.items():
        if fld not in rec:
            errs.append(f"{at}: field '{fld}' is missing")
            continue
        v = rec[fld]
        if v is None:
            if not nullable:
                errs.append(f"{at}: field '{fld}' is null")
            continue
        if isinstance(v, bool) or not isinstance(v, types):
            errs.append(
                f"{at}: field '{fld}' has type {type(v).__name__}, expected {'/'.join(t.__name__ for t in types)}"
            )
    for v in _walk_numbers(rec):
        if not _finite(v):
            errs.append(f"{at}: contains NaN or inf (a record must hold finite numbers or null)")
            break
    if errs:
        return errs
    st = rec["status"]
    if st not in STATUSES:
        errs.append(f"{at}: field 'status' is {st!r}, expected one of {', '.join(STATUSES)}")
    if sub_name is not None and rec["model"] != sub_name:
        errs.append(f"{at}: field 'model' is {rec['model']!r} but submission.yaml names {sub_name!r}")
    if st == "ok":
        for fld in ("mse", "nmse", "mse_per_step"):
            if rec[fld] is None:
                errs.append(f"{at}: field '{fld}' is null in a run with status ok")
        if rec["mse"] is not None and rec["mse"] < 0:
            errs.append(f"{at}: field 'mse' is negative")
        steps = rec["mse_per_step"]
        if isinstance(steps, list) and (len(steps) != rec["m"] or not all(isinstance(s, NUM) for s in steps)):
            errs.append(f"{at}: field 'mse_per_step' must hold m = {rec['m']} numbers, has {len(steps)}")
    elif st == "failed" and not rec.get("error"):
        errs.append(f"{at}: field 'error' must say why a failed run failed")
    return errs


def validate_folder(
    folder: str | Path,
    *,
    protocol_loader: Callable[[str], Protocol] = load_protocol,
    current_sha: Callable[[str, str | None], str | None] | None = None,
) -> Report:
    """Validate one ``leaderboard/results/<name>/`` folder; never raises for bad content."""
    folder = Path(folder)
    rep = Report(folder=folder)
    sha_of = current_sha or (lambda spec, preset: runner.current_dataset_sha256(spec, preset))
    try:
        rep.submission = load_submission(folder / SUBMISSION_FILE)
    except (SubmissionError, FileNotFoundError) as exc:
        rep.errors.append(str(exc))
    res_path = folder / RESULTS_FILE
    if not res_path.exists():
        rep.errors.append(f"{res_path}: results.jsonl not found (run `dynfm bench run` first)")
        return rep
    try:
        rep.records = ResultsFile(res_path).read()
    except ValueError as exc:
        rep.errors.append(str(exc))
        return rep
    if not rep.records:
        rep.errors.append(f"{res_path}: no records")
        return rep
    sub = rep.submission
    schema_ok = True
    for i, rec in enumerate(rep.records, 1):
        errs = check_record(rec, i, str(res_path), sub.name if sub else None)
        rep.errors += errs
        schema_ok &= not errs
    if not schema_ok:
        return rep

    # duplicates
    seen: dict[tuple, int] = {}
    for i, rec in enumerate(rep.records, 1):
        k = run_key(rec)
        if k in seen:
            rep.errors.append(
                f"{res_path}: line {i} duplicates line {seen[k]} (dataset {rec['dataset']}, "
                f"fraction {rec['fraction']:g}, repeat {rec['repeat']})"
            )
        else:
            seen[k] = i

    # failures
    failed = [(i, r) for i, r in enumerate(rep.records, 1) if r["status"] == "failed"]
    if failed:
        i, r = failed[0]
        rep.errors.append(
            f"{res_path}: {len(failed)} run(s) failed, e.g. line {i}: {r.get('error')} "
            "(fix the model, then `dynfm bench run ... --retry-failed`)"
        )

    # versions
    bad_versions = Counter(v for r in rep.records if (v := r["dynfm_version"]) and version_compatible(v))
    for v in sorted(bad_versions):
        rep.errors.append(f"{res_path}: {bad_versions[v]} record(s) {version_compatible(v)}")

    # protocol coverage, hashes
    by_proto: dict[str, list[dict[str, Any]]] = {}
    for r in rep.records:
        by_proto.setdefault(r["protocol"], []).append(r)
    evaluated: set[str] = set()
    for pname, recs in sorted(by_proto.items()):
        try:
            proto = protocol_loader(pname)
        except (FileNotFoundError, ValueError) as exc:
            rep.errors.append(f"{res_path}: records of protocol {pname!r} cannot be checked: {exc}")
            continue
        hashes = sorted({r["protocol_sha256"] for r in recs})
        if hashes != [proto.sha256]:
            old = ", ".join(h for h in hashes if h != proto.sha256)
            rep.errors.append(
                f"{res_path}: records of protocol {pname} have protocol_sha256 {old}, but "
                f"{proto.path} hashes to {proto.sha256}: rerun under the current protocol"
            )
            continue
        rep.protocols[pname] = proto
        evaluated |= {d.id for d in proto.datasets}
        zero_shot = all(float(r["fraction"]) == 0.0 for r in recs)
        if zero_shot and sub is not None and sub.kind in ("from-scratch", "fine-tuned"):
            rep.errors.append(f"{res_path}: a {sub.kind} submission must train, but every record is at fraction 0")
        expected = {(d.id, d.preset, round(f, 6), r) for d, f, r in proto.cells(zero_shot)}
        got = {(r["dataset"], r.get("preset"), round(float(r["fraction"]), 6), r["repeat"]) for r in recs}
        missing, extra = sorted(expected - got, key=str), sorted(got - expected, key=str)
        if missing:
            rep.errors.append(
                f"{res_path}: protocol {pname} is not fully covered: {len(missing)} of "
                f"{len(expected)} runs missing, e.g. {_cells(missing)} (rerun `dynfm bench run`)"
            )
        if extra:
            rep.errors.append(f"{res_path}: {len(extra)} run(s) are not in protocol {pname}: {_cells(extra)}")
        for r in recs:
            if (r["c"], r["m"]) != (proto.c, proto.m):
                rep.errors.append(
                    f"{res_path}: a record has c={r['c']}, m={r['m']}; protocol {pname} has c={proto.c}, m={proto.m}"
                )
                break

    # one set of pretrained weights per protocol: records of two checkpoints are two models
    by_proto: dict[str, set[str | None]] = {}
    for r in rep.records:
        if r.get("status") == "ok":
            by_proto.setdefault(r["protocol"], set()).add(r.get("checkpoint_sha256"))
    for pname, shas in sorted(by_proto.items()):
        if len(shas) > 1:
            listed = ", ".join(sorted(s[:12] + "…" if s else "none recorded" for s in shas))
            rep.errors.append(
                f"{res_path}: protocol {pname}: runs used different pretrained checkpoints (checkpoint_sha256 "
                f"{listed}); rerun them all on one checkpoint, or submit each checkpoint under its own name"
            )

    # dataset versions
    by_ds: dict[tuple[str, str | None], set[str]] = {}
    for r in rep.records:
        by_ds.setdefault((r["dataset"], r.get("preset")), set()).add(r["dataset_sha256"])
    for (ds, preset), shas in sorted(by_ds.items(), key=str):
        label = ds + (f" (preset {preset})" if preset else "")
        try:
            cur = sha_of(ds, preset)
        except Exception as exc:  # noqa: BLE001 - a broken definition is a reason, not a crash
            rep.errors.append(f"{res_path}: dataset {label}: cannot read its current manifest: {exc}")
            continue
        if cur is None:
            rep.errors.append(
                f"{res_path}: dataset {label}: no current manifest to compare with "
                f"(build it: `dynfm datasets build {ds}`)"
            )
            continue
        for s in sorted(shas - {cur}):
            rep.errors.append(
                f"{res_path}: dataset {label}: results were computed on manifest sha256 {s}, "
                f"but the current manifest has sha256 {cur}: rerun on the current version"
            )

    # leakage
    if sub is not None:
        if sub.trained_on_eval_data and sub.kind != "reference":
            rep.errors.append(
                f"{folder / SUBMISSION_FILE}: field 'trained_on_eval_data' is true: a model that "
                "saw evaluation data is not ranked (list it as kind: reference, or retrain)"
            )
        if sub.kind == "zero-shot":
            leaked = sorted(
                {p.split("@")[0] for p in (sub.pretraining_data or [])} & {e.split("@")[0] for e in evaluated}
            )
            if leaked:
                rep.errors.append(
                    f"{folder / SUBMISSION_FILE}: field 'pretraining_data' names evaluated "
                    f"dataset(s) {leaked}: that is not zero-shot"
                )
    return rep


def _cells(cells: list[tuple]) -> str:
    shown = [f"{d}{'+' + p if p else ''} f={f:g} r={r}" for d, p, f, r in cells[:MAX_LISTED]]
    return "; ".join(shown) + (" ..." if len(cells) > MAX_LISTED else "")


def find_submissions(path: str | Path) -> list[Path]:
    """A results folder, or a folder of them (``leaderboard/results``)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such folder")
    if (path / RESULTS_FILE).exists() or (path / SUBMISSION_FILE).exists():
        return [path]
    subs = sorted(
        p for p in path.iterdir() if p.is_dir() and ((p / RESULTS_FILE).exists() or (p / SUBMISSION_FILE).exists())
    )
    if not subs:
        raise FileNotFoundError(
            f"{path}: neither a results folder (results.jsonl, submission.yaml) nor a folder of them"
        )
    return subs
