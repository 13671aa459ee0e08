"""``submission.yaml``: who a results folder belongs to and how its model was trained.

The leaderboard ranks like with like, so every submission says what kind of model it is:

* ``zero-shot`` — pretrained elsewhere, never trained on the evaluation datasets (runs at 0 %);
* ``fine-tuned`` — pretrained, then trained on each training subset of the protocol;
* ``from-scratch`` — trained only on each training subset;
* ``training-free`` — neither pretrained nor trained: a model a user writes down (an analytical
  extrapolator, a physics model with fixed constants) that runs at 0 % like a zero-shot model and
  is ranked like one, without the ``pretraining_data`` a zero-shot model must name;
* ``reference`` — not a competitor (persistence, the oracle with the true simulator, …):
  shown for scale, never ranked.

A ``training-free`` entry is ranked and a ``reference`` is not because a reference is there to
scale the table (some of them cheat: the oracle knows the true simulator), while a training-free
model is an honest competitor that simply needs no data. Which kind fits is a question of two
facts — was it pretrained, does it train on the protocol's data — so every message about a kind
says which kind those facts point to (`kind_hint`).

``trained_on_eval_data`` is the leakage flag: true when the model saw evaluation test data
(or its pretraining corpus contains the evaluation datasets); such a submission is refused
unless it is a reference. Errors name the file and the field, so a user can fix the YAML.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from dynfm.fileio import atomic_write_text, read_yaml

KINDS = ("zero-shot", "fine-tuned", "from-scratch", "reference", "training-free")
KIND_MEANING = {
    "zero-shot": "pretrained elsewhere, not trained on the protocol's data (needs pretraining_data)",
    "fine-tuned": "pretrained, then trained on each training subset (needs pretraining_data)",
    "from-scratch": "trained on each training subset only",
    "training-free": "neither pretrained nor trained (no fit, no pretraining_data); ranked",
    "reference": "shown for scale, never ranked",
}
RUNS_AT_ZERO = ("zero-shot", "training-free", "reference")  # kinds that run at fraction 0 only
FIELDS = ("name", "kind", "pretraining_data", "trained_on_eval_data", "n_params", "code", "notes")
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,79}$")
FILENAME = "submission.yaml"


class SubmissionError(ValueError):
    """A malformed submission.yaml; the message names the file and the field."""


def kind_hint(*, pretrained: bool, trains: bool) -> str:
    """The kind that two facts point to: was the model pretrained, does it train on the protocol's data."""
    if pretrained:
        return "fine-tuned" if trains else "zero-shot"
    return "from-scratch" if trains else "training-free"


@dataclass
class Submission:
    name: str
    kind: str
    trained_on_eval_data: bool = False
    pretraining_data: list[str] | None = None
    n_params: int | None = None
    code: str = ""
    notes: str = ""

    @property
    def zero_shot(self) -> bool:
        return self.kind == "zero-shot"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        return {k: d[k] for k in FIELDS}

    def save(self, path: str | Path) -> None:
        """Write atomically (temp file + rename) so a kill never leaves half a submission.yaml."""
        atomic_write_text(path, yaml.safe_dump(self.to_dict(), sort_keys=False))


def _repository_of(path: Path) -> Path | None:
    """The root of the git repository holding ``path`` (the nearest parent with a ``.git``), or None."""
    for parent in path.parents:
        if (parent / ".git").exists():
            return parent
    return None


def portable_code(code: str) -> str:
    """``code`` as a submission records it: a file path relative to the repository that holds it
    (``models/mine.py:Mine``), else the file's name (``mine.py:Mine``); URLs, modules and words stay.

    A results folder is shared and published; an absolute path of the machine that ran it tells a
    reader nothing and exposes that machine's layout."""
    if "://" in code:
        return code
    target, sep, attr = code.rpartition(":")
    if not sep or not (attr.isidentifier() or not attr):
        target, sep, attr = code, "", ""
    if not (target.endswith(".py") or "/" in target or "\\" in target):
        return code
    path = Path(target).expanduser()
    if not path.is_absolute() and ".." not in path.parts:
        return code  # already relative to where it was run, and inside it
    path = path.resolve()
    repo = _repository_of(path)
    rel = path.relative_to(repo).as_posix() if repo is not None else path.name
    return f"{rel}{sep}{attr}"


def _err(where: str, fld: str, msg: str) -> SubmissionError:
    return SubmissionError(f"{where}: field '{fld}': {msg}")


def parse_submission(raw: Any, where: str) -> Submission:
    """Validate a submission mapping; every problem is reported with its field name."""
    if not isinstance(raw, dict):
        raise SubmissionError(f"{where}: expected a mapping with fields {', '.join(FIELDS)}")
    unknown = sorted(str(k) for k in set(raw) - set(FIELDS))
    if unknown:
        raise _err(where, unknown[0], f"unknown field (allowed: {', '.join(FIELDS)})")
    name = raw.get("name")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise _err(where, "name", f"must be 1-80 characters of letters, digits, '.', '_' or '-', got {name!r}")
    kind = raw.get("kind")
    if kind not in KINDS:
        meanings = "; ".join(f"{k}: {v}" for k, v in KIND_MEANING.items())
        raise _err(where, "kind", f"must be one of {', '.join(KINDS)}, got {kind!r} ({meanings})")
    if "trained_on_eval_data" not in raw:
        raise _err(where, "trained_on_eval_data", "is required (true or false: did the model see evaluation data?)")
    leak = raw["trained_on_eval_data"]
    if not isinstance(leak, bool):
        raise _err(where, "trained_on_eval_data", f"must be true or false, got {leak!r}")
    pre = raw.get("pretraining_data")
    if isinstance(pre, str):
        pre = [pre]
    if pre is not None and (not isinstance(pre, list) or not all(isinstance(p, str) and p for p in pre)):
        raise _err(where, "pretraining_data", f"must be a dataset id or a list of them, got {pre!r}")
    if kind in ("zero-shot", "fine-tuned") and not pre:
        other = kind_hint(pretrained=False, trains=kind == "fine-tuned")
        raise _err(
            where,
            "pretraining_data",
            f"is required for kind {kind} (which corpus was it pretrained on?); a model that was not pretrained "
            f"is kind {other}",
        )
    if kind == "training-free" and pre:
        raise _err(
            where,
            "pretraining_data",
            f"is {pre}, but kind training-free means no pretraining; a pretrained model that does not train on "
            "the protocol's data is kind zero-shot",
        )
    n_params = raw.get("n_params")
    if n_params is not None and (isinstance(n_params, bool) or not isinstance(n_params, int) or n_params < 0):
        raise _err(where, "n_params", f"must be a non-negative integer or empty, got {n_params!r}")
    for fld in ("code", "notes"):
        v = raw.get(fld, "")
        if v is None:
            v = ""
        if not isinstance(v, str):
            raise _err(where, fld, f"must be a string, got {v!r}")
    return Submission(
        name=name,
        kind=kind,
        trained_on_eval_data=leak,
        pretraining_data=pre,
        n_params=n_params,
        code=raw.get("code") or "",
        notes=raw.get("notes") or "",
    )


def load_submission(path: str | Path) -> Submission:
    """Read ``submission.yaml`` (a file, or the results folder holding it)."""
    path = Path(path)
    if path.is_dir():
        path = path / FILENAME
    if not path.exists():
        raise FileNotFoundError(f"{path}: submission.yaml not found")
    raw = read_yaml(path, SubmissionError)
    return parse_submission(raw, str(path))
