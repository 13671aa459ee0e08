"""Benchmark protocols: ``benchmark/<profile>.yaml`` loaded, validated and hashed.

A protocol fixes everything that makes two scores comparable: the datasets (pinned to a
version, optionally a build preset), the data fractions and repeats, the window sizes ``c`` and
``m``, each model's training budget (keyword arguments given to the model) and the harness
timeouts. Its hash — sha256 of the validated protocol as canonical JSON, so comments and key
order do not matter but every number does — goes into every results record; the leaderboard
refuses to compare records of different hashes.

File format (every field is checked; an error names the file and the field)::

    name: smoke                   # [a-z0-9_-]+, the profile name used on the command line
    description: CI, a couple of minutes
    c: 32                         # context steps
    m: 32                         # horizon steps
    fractions: [0.02, 1.0]        # data fractions for models that train (> 0, <= 1)
    repeats: 2                    # repeat r: training subset r of the manifest and seed seed + r
    zero_shot_repeats: 1          # zero-shot models run at fraction 0; repeats only change the seed
    seed: 0
    batch_size: 1024              # test windows per predict call
    example_window: 0             # test window whose trajectory is stored for plots (repeat 0)
    timeouts: {fit_s: 600, predict_s: 300}
    datasets:
      - id: cartpole-fixed-zero@v1
        preset: small             # optional build preset of the dataset
        fractions: [0.02, 1.0]    # optional override; [] = zero-shot models only
        max_test_windows: 500     # optional: the first N test windows only
        splits: {train: fewshot-train, val: fewshot-train, test: fewshot-test}
                                  # optional: which manifest splits play train / val / test
                                  # (default train / val / test); a custom train split is used
                                  # whole, so its fractions must be [1.0]
        val_holdout: {last_fraction: 0.25}   # optional: validate on the last 25 % of the windows of
                                  # each run of the train split, not on a val split (no splits.val;
                                  # fractions [1.0]); dynfm.harness.val_holdout
      - id: my-rig-hw@v1          # a transfer entry: tested on my-rig-hw ...
        train_on: cartpole-random-pink@v1   # ... trained and validated on another dataset
                                  # (or {id: NAME@vN, preset: small}); fractions, repeats and
                                  # splits.train / splits.val then refer to that dataset
        dt_tolerance: 0.02        # optional, transfer only: relative tolerance on the sample time
        simulation: {unit: mV, scale: 1000}   # optional: also score free-run simulation RMSE over
                                  # the whole test record, in unit = scale x the data's units
                                  # (dynfm.harness.simulation; the test split must be one record)
    budgets:                      # per model name: kwargs passed to the model's constructor
      fnn: {max_epochs: 5, max_seconds: 30}
      "*": {}                     # any other model

Transfer entries answer "trained on the standard data, how well does a model predict my rig?".
Both datasets must share the state and action schema — names, units, ``d_x``, ``d_u`` and the
sample time within ``dt_tolerance`` — because a model trained on one is handed the other's
windows as if they were the same quantities: `check_datasets` compares the definitions before
anything runs (or is written), and the runner compares the measured sample times once the data is
loaded. A protocol lists each test dataset once (its records are keyed by the test dataset), so
an in-domain and a transfer entry of one rig go in two protocols. docs/protocols.md documents
every field.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

NAME_RE = re.compile(r"^[a-z0-9][a-z0-9_-]*$")
DATASET_RE = re.compile(r"^[a-z0-9][a-z0-9-]*@v[0-9]+$")
TOP_FIELDS = {
    "name",
    "description",
    "c",
    "m",
    "fractions",
    "repeats",
    "zero_shot_repeats",
    "seed",
    "batch_size",
    "example_window",
    "timeouts",
    "datasets",
    "budgets",
    "require_cost",
    "ladder",
}
DATASET_FIELDS = {
    "id", "preset", "fractions", "max_test_windows", "splits", "train_on", "dt_tolerance", "simulation"
}
SIMULATION_FIELDS = {"unit", "scale"}
TRAIN_ON_FIELDS = {"id", "preset"}
DEFAULT_DT_TOLERANCE = 0.02  # relative: 2 % of the sample time (a logged 50 Hz rig jitters well below that)
SCHEMA_FIELDS = ("d_x", "d_u", "state_names", "state_units", "action_names", "action_units")
SPLIT_ROLES = ("train", "val", "test")
SPLIT_RE = re.compile(r"^[a-z0-9][a-z0-9_-]*$")
TIMEOUT_FIELDS = {"fit_s", "predict_s"}
# a dataset entry's validation held out of its training split (`dynfm.harness.val_holdout`)
VAL_HOLDOUT_FIELDS = {"last_fraction"}
DATASET_FIELDS = DATASET_FIELDS | {"val_holdout"}


class ProtocolError(ValueError):
    """A protocol file that breaks the format; the message names the file and the field."""


@dataclass(frozen=True)
class DatasetEntry:
    """One dataset of a protocol."""

    id: str
    preset: str | None
    fractions: tuple[float, ...]
    max_test_windows: int | None
    train_split: str = "train"
    val_split: str = "val"
    test_split: str = "test"
    # the last fraction of each run of the train split validates (``val_split`` is then the train split)
    val_holdout: float | None = None
    train_id: str | None = None  # transfer: the dataset trained and validated on (None: ``id`` itself)
    train_preset: str | None = None
    dt_tolerance: float = DEFAULT_DT_TOLERANCE
    simulation: tuple[str, float] | None = None  # (unit, scale) of the free-run simulation RMSE

    @property
    def custom_splits(self) -> bool:
        return (self.train_split, self.val_split, self.test_split) != SPLIT_ROLES

    @property
    def key(self) -> str:
        """How the dataset is named in records: ``id@vN`` (``+preset`` when built from a preset)."""
        return self.id if not self.preset else f"{self.id}+{self.preset}"

    @property
    def transfer(self) -> bool:
        """Trains (and validates) on another dataset than it tests on."""
        return self.train_id is not None

    @property
    def train_source(self) -> DatasetEntry:
        """The entry whose splits the training subsets and validation come from (itself unless transfer)."""
        if not self.transfer:
            return self
        return DatasetEntry(
            id=str(self.train_id),
            preset=self.train_preset,
            fractions=self.fractions,
            max_test_windows=None,
            train_split=self.train_split,
            val_split=self.val_split,
            test_split=self.test_split,
            val_holdout=self.val_holdout,
        )


@dataclass(frozen=True)
class Protocol:
    """A validated protocol; `sha256` identifies it in results."""

    name: str
    description: str
    c: int
    m: int
    fractions: tuple[float, ...]
    repeats: int
    zero_shot_repeats: int
    seed: int
    batch_size: int
    example_window: int
    fit_timeout_s: float
    predict_timeout_s: float
    datasets: tuple[DatasetEntry, ...]
    budgets: dict[str, dict[str, Any]] = field(hash=False)
    sha256: str = ""
    path: str = ""
    # every ok record of a fit must carry the cost fields (docs/protocols.md, "Cost fields")
    require_cost: bool = False
    # a rung of a budget ladder: {"name": the ladder, "rung": 1, 2, …} (docs/protocols.md, "Budget ladders")
    ladder: dict[str, Any] | None = field(default=None, hash=False)

    def dataset(self, key: str) -> DatasetEntry:
        for d in self.datasets:
            if key in (d.key, d.id):
                return d
        raise KeyError(f"protocol {self.name}: no dataset {key!r}; it has {[d.key for d in self.datasets]}")

    def budget(self, model: str, *former: str) -> dict[str, Any]:
        """Training budget (constructor kwargs) of a model: its own entry, else that of the first of
        its ``former`` names that has one (a renamed built-in: `dynfm.models.catalog.budget_keys`), else ``"*"``."""
        for key in (model, *former):
            if key in self.budgets:
                return dict(self.budgets[key])
        return dict(self.budgets.get("*", {}))

    def cells(self, zero_shot: bool, datasets: list[str] | None = None) -> list[tuple[DatasetEntry, float, int]]:
        """The (dataset, fraction, repeat) matrix of one model, in a stable order.

        A zero-shot model runs at fraction 0 on every dataset (``zero_shot_repeats`` times);
        a model that trains runs at each fraction of the dataset, ``repeats`` times.
        """
        out = []
        for d in self.datasets:
            if datasets and d.key not in datasets and d.id not in datasets and d.id.split("@")[0] not in datasets:
                continue
            if zero_shot:
                out += [(d, 0.0, r) for r in range(self.zero_shot_repeats)]
            else:
                out += [(d, f, r) for f in d.fractions for r in range(self.repeats)]
        return out


def field_error(where: str, fld: str, msg: str) -> ProtocolError:
    """The error of one field of a protocol file: ``<file>: field '<field>': <msg>``."""
    return ProtocolError(f"{where}: field '{fld}': {msg}")


def _int(raw: dict, key: str, where: str, *, default: Any = None, minimum: int = 0) -> int:
    v = raw.get(key, default)
    if v is None:
        raise field_error(where, key, "is required")
    if isinstance(v, bool) or not isinstance(v, int):
        raise field_error(where, key, f"must be an integer, got {v!r}")
    if v < minimum:
        raise field_error(where, key, f"must be >= {minimum}, got {v}")
    return v


def _num(v: Any, where: str, key: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise field_error(where, key, f"must be a finite number, got {v!r}")
    return float(v)


def _fractions(v: Any, where: str, key: str, *, allow_empty: bool) -> tuple[float, ...]:
    if not isinstance(v, list) or (not v and not allow_empty):
        raise field_error(
            where, key, f"must be a {'' if allow_empty else 'non-empty '}list of numbers in (0, 1], got {v!r}"
        )
    out = []
    for f in v:
        f = _num(f, where, key)
        if not 0.0 < f <= 1.0:
            raise field_error(where, key, f"fractions must lie in (0, 1] (zero-shot is implied), got {f}")
        out.append(f)
    if len(set(out)) != len(out):
        raise field_error(where, key, f"has duplicates: {v}")
    return tuple(sorted(out))


def _splits(v: Any, where: str, key: str) -> tuple[str, str, str]:
    """``{train: A, val: B, test: C}`` (any subset of the roles) → the split name of each role."""
    if v is None:
        return SPLIT_ROLES
    if not isinstance(v, dict):
        raise field_error(where, key, f"must be a mapping {{train: NAME, val: NAME, test: NAME}}, got {v!r}")
    bad = sorted(set(v) - set(SPLIT_ROLES))
    if bad:
        raise field_error(where, f"{key}.{bad[0]}", f"unknown role (allowed: {', '.join(SPLIT_ROLES)})")
    out = []
    for role in SPLIT_ROLES:
        name = v.get(role, role)
        if not isinstance(name, str) or not SPLIT_RE.match(name):
            raise field_error(where, f"{key}.{role}", f"must be a split name of the dataset's manifest, got {name!r}")
        out.append(name)
    return out[0], out[1], out[2]


def _val_holdout(d: dict[str, Any], fr: tuple[float, ...], where: str, fld: str) -> float | None:
    """``val_holdout: {last_fraction: F}`` of a dataset entry: validation is the last part of each run
    of the train split (`dynfm.harness.val_holdout`), so no ``splits.val``, and the split is used whole."""
    raw = d.get("val_holdout")
    if raw is None:
        return None
    if not isinstance(raw, dict) or set(raw) != VAL_HOLDOUT_FIELDS:
        raise field_error(where, f"{fld}.val_holdout", f"must be a mapping {{last_fraction: F}}, got {raw!r}")
    f = _num(raw["last_fraction"], where, f"{fld}.val_holdout.last_fraction")
    if not 0.0 < f < 1.0:
        raise field_error(where, f"{fld}.val_holdout.last_fraction", f"must lie in (0, 1), got {f}")
    if "val" in (d.get("splits") or {}):
        raise field_error(
            where, f"{fld}.splits.val", "val_holdout validates on the train split's held-out windows: drop splits.val"
        )
    if fr not in ((), (1.0,)):
        raise field_error(
            where,
            f"{fld}.fractions",
            f"val_holdout holds out of the whole train split: fractions must be [1.0] or [], got {list(fr)}",
        )
    return f


def _canonical_entry(d: DatasetEntry) -> dict[str, Any]:
    """What of a dataset entry is hashed. Default splits add nothing, so older protocols keep their hash."""
    out: dict[str, Any] = {
        "id": d.id,
        "preset": d.preset,
        "fractions": list(d.fractions),
        "max_test_windows": d.max_test_windows,
    }
    if d.custom_splits:
        out["splits"] = {"train": d.train_split, "val": d.val_split, "test": d.test_split}
    if d.val_holdout is not None:  # absent otherwise, so protocols without it keep their hash
        out["val_holdout"] = {"last_fraction": d.val_holdout}
    if d.transfer:  # absent otherwise, so protocols without transfer keep their hash
        out["train_on"] = {"id": d.train_id, "preset": d.train_preset}
        out["dt_tolerance"] = d.dt_tolerance
    if d.simulation is not None:  # absent otherwise, so protocols without it keep their hash
        out["simulation"] = {"unit": d.simulation[0], "scale": d.simulation[1]}
    return out


def _simulation(raw: Any, where: str, fld: str) -> tuple[str, float] | None:
    """``simulation: {unit, scale}`` of a dataset entry: the unit the simulation RMSE is reported in
    and its factor from the data's units (1000 for mV of a dataset in V)."""
    if raw is None:
        return None
    if not isinstance(raw, dict) or set(raw) != SIMULATION_FIELDS:
        raise field_error(where, f"{fld}.simulation", f"must be a mapping {{unit, scale}}, got {raw!r}")
    unit = raw["unit"]
    if not isinstance(unit, str) or not unit.strip():
        raise field_error(where, f"{fld}.simulation.unit", f"must be a unit name, got {unit!r}")
    scale = _num(raw["scale"], where, f"{fld}.simulation.scale")
    if scale <= 0:
        raise field_error(where, f"{fld}.simulation.scale", f"must be > 0, got {scale!r}")
    return unit, scale


def _train_on(d: dict[str, Any], where: str, fld: str) -> tuple[str | None, str | None, float]:
    """``train_on`` (a pinned id, or ``{id, preset}``) and ``dt_tolerance`` of a dataset entry."""
    raw = d.get("train_on")
    if raw is None:
        if "dt_tolerance" in d:
            raise field_error(where, f"{fld}.dt_tolerance", "applies to a transfer entry only (add train_on: NAME@vN)")
        return None, None, DEFAULT_DT_TOLERANCE
    if isinstance(raw, str):
        raw = {"id": raw}
    if not isinstance(raw, dict):
        raise field_error(
            where, f"{fld}.train_on", f"must be a dataset id NAME@vN or {{id: NAME@vN, preset: P}}, got {raw!r}"
        )
    bad = sorted(set(raw) - TRAIN_ON_FIELDS)
    if bad:
        raise field_error(where, f"{fld}.train_on.{bad[0]}", f"unknown field (allowed: {sorted(TRAIN_ON_FIELDS)})")
    tid = raw.get("id")
    if not isinstance(tid, str) or not DATASET_RE.match(tid):
        raise field_error(
            where, f"{fld}.train_on.id", f"must be a dataset id pinned to a version (NAME@vN), got {tid!r}"
        )
    tpreset = raw.get("preset")
    if tpreset is not None and (not isinstance(tpreset, str) or not tpreset):
        raise field_error(where, f"{fld}.train_on.preset", f"must be a preset name, got {tpreset!r}")
    tol = _num(d.get("dt_tolerance", DEFAULT_DT_TOLERANCE), where, f"{fld}.dt_tolerance")
    if not 0.0 <= tol < 1.0:
        raise field_error(where, f"{fld}.dt_tolerance", f"a relative tolerance in [0, 1), got {tol}")
    if tid == d.get("id") and tpreset == d.get("preset"):
        raise field_error(where, f"{fld}.train_on", "names the dataset tested on: drop train_on for an in-domain entry")
    return tid, tpreset, tol


def parse_protocol(raw: Any, where: str) -> Protocol:
    """Validate a protocol mapping (as read from YAML) and compute its hash."""
    if not isinstance(raw, dict):
        raise ProtocolError(f"{where}: expected a mapping at the top level, got {type(raw).__name__}")
    unknown = sorted(set(raw) - TOP_FIELDS)
    if unknown:
        raise field_error(where, unknown[0], f"unknown field (allowed: {', '.join(sorted(TOP_FIELDS))})")
    name = raw.get("name")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise field_error(where, "name", f"must match {NAME_RE.pattern}, got {name!r}")
    desc = raw.get("description", "")
    if not isinstance(desc, str):
        raise field_error(where, "description", "must be a string")
    c = _int(raw, "c", where, minimum=1)
    m = _int(raw, "m", where, minimum=1)
    fractions = _fractions(raw.get("fractions"), where, "fractions", allow_empty=False)
    repeats = _int(raw, "repeats", where, minimum=1)
    zrep = _int(raw, "zero_shot_repeats", where, default=1, minimum=1)
    seed = _int(raw, "seed", where, default=0)
    batch = _int(raw, "batch_size", where, default=1024, minimum=1)
    example = _int(raw, "example_window", where, default=0)
    to = raw.get("timeouts", {}) or {}
    if not isinstance(to, dict):
        raise field_error(where, "timeouts", "must be a mapping {fit_s, predict_s}")
    bad = sorted(set(to) - TIMEOUT_FIELDS)
    if bad:
        raise field_error(where, f"timeouts.{bad[0]}", f"unknown field (allowed: {sorted(TIMEOUT_FIELDS)})")
    fit_s = _num(to.get("fit_s", 3600), where, "timeouts.fit_s")
    pred_s = _num(to.get("predict_s", 600), where, "timeouts.predict_s")
    if fit_s <= 0 or pred_s <= 0:
        raise field_error(where, "timeouts", "timeouts must be > 0 seconds")

    ds_raw = raw.get("datasets")
    if not isinstance(ds_raw, list) or not ds_raw:
        raise field_error(where, "datasets", "must be a non-empty list of {id: NAME@vN, ...}")
    datasets = []
    for i, d in enumerate(ds_raw):
        fld = f"datasets[{i}]"
        if isinstance(d, str):
            d = {"id": d}
        if not isinstance(d, dict):
            raise field_error(where, fld, f"must be a mapping with 'id', got {d!r}")
        bad = sorted(set(d) - DATASET_FIELDS)
        if bad:
            raise field_error(where, f"{fld}.{bad[0]}", f"unknown field (allowed: {sorted(DATASET_FIELDS)})")
        did = d.get("id")
        if not isinstance(did, str) or not DATASET_RE.match(did):
            raise field_error(where, f"{fld}.id", f"must be a dataset id pinned to a version (NAME@vN), got {did!r}")
        preset = d.get("preset")
        if preset is not None and (not isinstance(preset, str) or not preset):
            raise field_error(where, f"{fld}.preset", f"must be a preset name, got {preset!r}")
        fr = _fractions(d["fractions"], where, f"{fld}.fractions", allow_empty=True) if "fractions" in d else fractions
        mtw = d.get("max_test_windows")
        if mtw is not None:
            mtw = _int(d, "max_test_windows", where + f" {fld}", minimum=1)
        roles = _splits(d.get("splits"), where, f"{fld}.splits")
        train_id, train_preset, dt_tol = _train_on(d, where, fld)
        sim = _simulation(d.get("simulation"), where, fld)
        if roles[0] != "train" and fr not in ((), (1.0,)):
            raise field_error(
                where,
                f"{fld}.fractions",
                f"a custom train split ({roles[0]!r}) is used whole: fractions must be [1.0] or [], got {list(fr)}",
            )
        holdout = _val_holdout(d, fr, where, fld)
        datasets.append(
            DatasetEntry(
                id=did,
                preset=preset,
                fractions=fr,
                max_test_windows=mtw,
                train_split=roles[0],
                val_split=roles[0] if holdout is not None else roles[1],
                test_split=roles[2],
                val_holdout=holdout,
                train_id=train_id,
                train_preset=train_preset,
                dt_tolerance=dt_tol,
                simulation=sim,
            )
        )
    keys = [d.key for d in datasets]
    if len(set(keys)) != len(keys):
        raise field_error(where, "datasets", f"lists a dataset twice: {keys}")

    budgets = raw.get("budgets", {}) or {}
    if not isinstance(budgets, dict):
        raise field_error(where, "budgets", "must be a mapping model name -> {kwarg: value}")
    for k, v in budgets.items():
        if not isinstance(k, str) or not isinstance(v, dict) or not all(isinstance(a, str) for a in v):
            raise field_error(where, f"budgets.{k}", f"must be a mapping of keyword arguments, got {v!r}")

    require_cost = raw.get("require_cost", False)
    if not isinstance(require_cost, bool):
        raise field_error(where, "require_cost", f"must be true or false, got {require_cost!r}")
    ladder = _ladder(raw.get("ladder"), budgets, where)
    canonical = {
        "name": name,
        "c": c,
        "m": m,
        "fractions": list(fractions),
        "repeats": repeats,
        "zero_shot_repeats": zrep,
        "seed": seed,
        "batch_size": batch,
        "example_window": example,
        "timeouts": {"fit_s": fit_s, "predict_s": pred_s},
        "datasets": [_canonical_entry(d) for d in datasets],
        "budgets": budgets,
    }
    if require_cost:  # only where set, so the hash of every protocol without them stays what it was
        canonical["require_cost"] = True
    if ladder is not None:
        canonical["ladder"] = ladder
    digest = hashlib.sha256(json.dumps(canonical, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    return Protocol(
        name=name,
        description=desc,
        c=c,
        m=m,
        fractions=fractions,
        repeats=repeats,
        zero_shot_repeats=zrep,
        seed=seed,
        batch_size=batch,
        example_window=example,
        fit_timeout_s=fit_s,
        predict_timeout_s=pred_s,
        datasets=tuple(datasets),
        budgets={k: dict(v) for k, v in budgets.items()},
        sha256=digest,
        path=where,
        require_cost=require_cost,
        ladder=ladder,
    )


# the budget options that count optimizer steps or epochs: a rung that sets one below 1 runs no step
STEP_OPTIONS = ("steps", "max_steps", "max_epochs", "epochs")


def _ladder(raw: Any, budgets: dict[str, Any], where: str) -> dict[str, Any] | None:
    """``ladder: {name, rung}``: this protocol is one rung of a budget ladder; every budget of a rung
    must allow at least one optimizer step (a rung without one measures nothing)."""
    if raw is None:
        return None
    if not isinstance(raw, dict) or set(raw) != {"name", "rung"}:
        raise field_error(where, "ladder", f"must be a mapping {{name, rung}}, got {raw!r}")
    if not isinstance(raw["name"], str) or not NAME_RE.match(raw["name"]):
        raise field_error(where, "ladder.name", f"must match {NAME_RE.pattern}, got {raw['name']!r}")
    rung = raw["rung"]
    if not isinstance(rung, int) or isinstance(rung, bool) or rung < 1:
        raise field_error(where, "ladder.rung", f"must be an integer >= 1, got {rung!r}")
    for model, opts in budgets.items():
        for k in STEP_OPTIONS:
            v = opts.get(k)
            if v is not None and (not isinstance(v, (int, float)) or isinstance(v, bool) or v < 1):
                raise field_error(
                    where,
                    f"budgets.{model}.{k}",
                    f"ladder {raw['name']} rung {rung}: {k} = {v!r} leaves no optimizer step in the budget",
                )
    return {"name": raw["name"], "rung": rung}
