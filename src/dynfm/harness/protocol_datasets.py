"""The datasets of a protocol: every one defined, and a transfer pair sharing its schema and sample time.

`check_datasets` compares the dataset definitions before anything runs (or is written);
`check_dt` compares sample times, stated (``generator.dt``) or measured once the data is loaded
(`dynfm.harness.run_data`). Errors name the protocol file and field (docs/protocols.md).
"""

from __future__ import annotations

import math
from typing import Any

from dynfm.data import registry
from dynfm.harness.protocol import SCHEMA_FIELDS, DatasetEntry, Protocol, field_error


def check_datasets(protocol: Protocol) -> None:
    """Every dataset of the protocol is defined (with its preset), and a transfer pair shares its schema.

    Run before anything is written or run: a missing dataset or a mismatched pair is a
    `ProtocolError` naming the protocol file and field and, for a schema mismatch, both dataset
    definitions and the schema field. Sample times stated in both definitions (``generator.dt``)
    are compared here; measured ones (recordings) by `check_dt` once the data is loaded."""
    def definition(spec: str, preset: str | None, fld: str) -> Any:
        try:
            d = registry.resolve(spec)
            cfg = d.resolved_config(preset)
        except (KeyError, ValueError, FileNotFoundError) as exc:
            msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
            raise field_error(protocol.path, fld, str(msg)) from exc
        return d, cfg

    for i, e in enumerate(protocol.datasets):
        fld = f"datasets[{i}]"
        test_def, test_cfg = definition(e.id, e.preset, f"{fld}.id" if not e.preset else f"{fld}.preset")
        if not e.transfer:
            continue
        train_fld = f"{fld}.train_on" + (".preset" if e.train_preset else "")
        train_def, train_cfg = definition(str(e.train_id), e.train_preset, train_fld)
        a, b = train_cfg.get("schema") or {}, test_cfg.get("schema") or {}
        for key in SCHEMA_FIELDS:
            if a.get(key) != b.get(key):
                raise field_error(
                    protocol.path,
                    f"{fld}.train_on",
                    f"{e.train_id} and {e.id} do not share a schema: field 'schema.{key}' is {a.get(key)!r} in "
                    f"{train_def.folder / 'config.yaml'} but {b.get(key)!r} in {test_def.folder / 'config.yaml'}; "
                    "a transfer trains on one and tests on the other, so states and actions must be the same "
                    "quantities in the same units",
                )
        dt_a, dt_b = (c.get("generator", {}).get("dt") for c in (train_cfg, test_cfg))
        if isinstance(dt_a, (int, float)) and isinstance(dt_b, (int, float)):
            where = f"field 'generator.dt' of {train_def.folder / 'config.yaml'} and {test_def.folder / 'config.yaml'}"
            check_dt(protocol, e, float(dt_a), float(dt_b), where)


def check_dt(protocol: Protocol, e: DatasetEntry, dt_train: float, dt_test: float, source: str) -> None:
    """The sample times of a transfer pair agree within the entry's ``dt_tolerance`` (relative)."""
    if not (math.isfinite(dt_train) and math.isfinite(dt_test)) or dt_train <= 0 or dt_test <= 0:
        return
    rel = abs(dt_train - dt_test) / max(dt_train, dt_test)
    if rel > e.dt_tolerance:
        i = protocol.datasets.index(e)
        raise field_error(
            protocol.path,
            f"datasets[{i}].dt_tolerance",
            f"{e.train_id} samples every {dt_train:.6g} s but {e.id} every {dt_test:.6g} s ({source}): they differ "
            f"by {rel:.1%}, more than the tolerance {e.dt_tolerance:g}; resample one of them (e.g. "
            "`dynfm datasets import --resample-factor K`) or state a larger dt_tolerance",
        )
