"""The generator section of an ``rkhs-mech`` config: typed reads, ranges, errors naming the field.

`validate_generator` checks the section and returns it parsed (ranges as tuples); the generation
(`dynfm.data.builders.rkhs_mech_sim`) and the builder (`dynfm.data.builders.rkhs_mech`) read only
the parsed form. The kinds below are the codes stored in a row's ``params``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from dynfm.data.builders import as_range
from dynfm.data.trajectory import DataError

ORDER_KINDS = ("blocked", "interleaved", "random")
MODE_KINDS = ("stable", "unstable", "free")
INPUT_KINDS = ("step", "pink", "feedback")
INPUT_NONE = 3  # input-kind code of a row without inputs (d_u = 0)
INPUT_NAMES = (*INPUT_KINDS, "none")

# ---------------------------------------------------------------------------------------- config
class _Checker:
    """Typed reads of the generator section; every error names the file and the field."""

    def __init__(self, where: str, section: dict[str, Any], prefix: str = "generator") -> None:
        self.where, self.g, self.prefix = where, section, prefix

    def fail(self, field: str, msg: str) -> DataError:
        return DataError(f"{self.where}: {self.prefix}.{field} {msg}")

    def sub(self, field: str) -> _Checker:
        v = self.g.get(field)
        if not isinstance(v, dict):
            raise self.fail(field, f"must be a mapping, got {v!r}")
        return _Checker(self.where, v, f"{self.prefix}.{field}")

    def get(self, field: str) -> Any:
        if field not in self.g:
            raise DataError(f"{self.where}: {self.prefix} lacks field {field!r}")
        return self.g[field]

    def number(self, field: str, *, lo: float | None = None, lo_open: bool = False, hi: float | None = None) -> float:
        v = self.get(field)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise self.fail(field, f"must be a finite number, got {v!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.fail(field, f"must be {'>' if lo_open else '>='} {lo}, got {v}")
        if hi is not None and v > hi:
            raise self.fail(field, f"must be <= {hi}, got {v}")
        return float(v)

    def integer(self, field: str, lo: int) -> int:
        v = self.get(field)
        if not isinstance(v, int) or isinstance(v, bool) or v < lo:
            raise self.fail(field, f"must be an integer >= {lo}, got {v!r}")
        return int(v)

    def range(self, field: str, *, lo: float | None = None, lo_open: bool = False) -> tuple[float, float]:
        v = self.get(field)
        if isinstance(v, (list, tuple)) and len(v) != 2:
            raise self.fail(field, f"must be a number or [low, high]; got the empty or malformed range {v!r}")
        a, b = as_range(v, field, self.where) if self.prefix == "generator" else _sub_range(v, self, field)
        if not (math.isfinite(a) and math.isfinite(b)):
            raise self.fail(field, f"must be finite, got {v!r}")
        if lo is not None and (a <= lo if lo_open else a < lo):
            raise self.fail(field, f"must lie {'above' if lo_open else 'at or above'} {lo}, got {v!r}")
        return a, b

    def int_range(self, field: str, lo: int) -> tuple[int, int]:
        v = self.get(field)
        ints = isinstance(v, (list, tuple)) and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
        ok = ints and len(v) == 2
        if not ok:
            raise self.fail(field, f"must be [low, high] of integers, got {v!r}")
        if v[0] > v[1]:
            raise self.fail(field, f"range {list(v)} is inverted (low > high)")
        if v[0] < lo:
            raise self.fail(field, f"must be >= {lo}, got {list(v)}")
        return int(v[0]), int(v[1])

    def choices(self, field: str, allowed: Sequence[int]) -> list[int]:
        v = self.get(field)
        vals = v if isinstance(v, list) else [v]
        if not vals or any(not isinstance(x, int) or isinstance(x, bool) or x not in allowed for x in vals):
            raise self.fail(field, f"must be a non-empty list of values in {list(allowed)}, got {v!r}")
        if len(set(vals)) != len(vals):
            raise self.fail(field, f"lists a value twice: {v!r}")
        return [int(x) for x in vals]

    def weights(self, field: str, names: Sequence[str], n: int | None = None) -> np.ndarray:
        """Non-negative weights, by name (a mapping over ``names``) or by position (a list of ``n``)."""
        v = self.get(field)
        if isinstance(v, dict):
            unknown = sorted(set(v) - set(names))
            if unknown:
                raise self.fail(field, f"has unknown kind(s) {unknown}; known: {list(names)}")
            vals = [v.get(name, 0) for name in names]
        elif isinstance(v, list) and n is not None:
            if len(v) != n:
                raise self.fail(field, f"must have {n} entries (one per choice), got {len(v)}")
            vals = v
        else:
            raise self.fail(field, f"must be a mapping of {list(names)} to weights, got {v!r}")
        if any(not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x) or x < 0 for x in vals):
            raise self.fail(field, f"weights must be finite numbers >= 0, got {v!r}")
        w = np.asarray(vals, dtype=np.float64)
        if w.sum() <= 0:
            raise self.fail(field, f"weights must not all be zero (an empty choice), got {v!r}")
        return w / w.sum()

    def prob(self, field: str) -> float:
        return self.number(field, lo=0.0, hi=1.0)


def _sub_range(v: Any, c: _Checker, field: str) -> tuple[float, float]:
    """`as_range` for a nested section: the error names the full dotted field."""
    try:
        return as_range(v, field, c.where)
    except DataError as exc:
        raise DataError(str(exc).replace(f"generator.{field}", f"{c.prefix}.{field}")) from None


def validate_generator(cfg: dict[str, Any]) -> dict[str, Any]:
    """Check the generator section of an ``rkhs-mech`` config; returns it parsed (ranges as tuples)."""
    where = f"datasets/{cfg.get('id', '?')}/config.yaml"
    raw = cfg.get("generator")
    if not isinstance(raw, dict):
        raise DataError(f"{where}: missing 'generator' section")
    c = _Checker(where, raw)
    g: dict[str, Any] = {}
    g["k"] = c.choices("k", (1, 2))
    g["k_weights"] = c.weights("k_weights", [str(k) for k in g["k"]], len(g["k"]))
    g["d_u"] = c.choices("d_u", (0, 1, 2))
    g["d_u_weights"] = c.weights("d_u_weights", [str(d) for d in g["d_u"]], len(g["d_u"]))
    g["order_weights"] = c.weights("order", ORDER_KINDS)
    g["dt"] = c.range("dt", lo=0.0, lo_open=True)
    g["substeps"] = c.integer("substeps", 1)
    g["omega"] = c.range("omega", lo=0.0, lo_open=True)
    g["mode_ratio"] = c.range("mode_ratio", lo=0.0, lo_open=True)
    g["mode_weights"] = c.weights("modes", MODE_KINDS)
    g["zeta"] = c.range("zeta", lo=0.0)
    lc = c.sub("limit_cycle")
    g["lc_p"] = lc.prob("p")
    g["lc_mu"] = lc.range("mu", lo=0.0, lo_open=True)
    g["lc_amplitude"] = lc.range("amplitude", lo=0.0, lo_open=True)
    g["input_gain"] = c.range("input_gain", lo=0.0)
    g["x0_amplitude"] = c.range("x0_amplitude", lo=0.0, lo_open=True)
    rk = c.sub("rkhs")
    g["n_support"] = rk.integer("n_support", 1)
    g["lengthscale"] = rk.range("lengthscale", lo=0.0, lo_open=True)
    g["sigma2"] = rk.number("sigma2", lo=0.0, lo_open=True)
    g["sigma_alpha"] = rk.number("sigma_alpha", lo=0.0, lo_open=True)
    g["norm"] = rk.range("norm", lo=0.0)
    g["z_range"] = rk.range("z_range")
    if g["z_range"][0] == g["z_range"][1]:
        raise rk.fail("z_range", f"must be a range of positive width, got {rk.get('z_range')!r}")
    inp = c.sub("inputs")
    g["u_max"] = inp.number("u_max", lo=0.0, lo_open=True)
    g["input_weights"] = inp.weights("kinds", INPUT_KINDS)
    g["step_switches"] = inp.int_range("step_switches", 0)
    g["pink_std"] = inp.range("pink_std", lo=0.0)
    g["fb_kp"] = inp.range("feedback_kp", lo=0.0)
    g["fb_kd"] = inp.range("feedback_kd", lo=0.0)
    g["fb_noise"] = inp.range("feedback_noise", lo=0.0)
    g["ref_switches"] = inp.int_range("reference_switches", 0)
    nz = c.sub("noise")
    g["noise_p"] = nz.prob("p")
    g["noise_std"] = nz.range("std", lo=0.0)
    g["quant_p"] = nz.prob("p_quant")
    g["quant_step"] = nz.range("quant", lo=0.0)
    g["x_guard"] = c.number("x_guard", lo=0.0, lo_open=True)
    g["context"] = c.integer("context", 1)
    g["tv_min"] = c.number("tv_min", lo=0.0)
    g["tv_max"] = c.number("tv_max", lo=0.0)
    if g["tv_min"] >= g["tv_max"]:
        raise c.fail("tv_min", f"({g['tv_min']}) must be < generator.tv_max ({g['tv_max']}): the TV range is empty")
    g["tv_delta"] = c.number("tv_delta", lo=0.0)
    g["n_bins"] = c.integer("n_bins", 1)
    g["tv_bins"] = raw.get("tv_bins", "linear")
    if g["tv_bins"] not in ("linear", "log"):
        raise c.fail("tv_bins", f"must be 'linear' or 'log', got {g['tv_bins']!r}")
    if g["tv_bins"] == "log" and g["tv_min"] <= 0:
        raise c.fail("tv_min", "must be > 0 for log-spaced TV bins (generator.tv_bins: log)")
    g["batch"] = int(raw.get("batch", 8192))
    g["oversample"] = float(raw.get("oversample", 2.0))
    g["max_attempts_factor"] = int(raw.get("max_attempts_factor", 50))
    if g["batch"] < 1 or g["oversample"] < 1.0 or g["max_attempts_factor"] < 1:
        raise c.fail("batch", "batch, max_attempts_factor must be >= 1 and oversample >= 1.0")

    schema = cfg.get("schema") or {}
    L, d_x, d_u = schema.get("L"), schema.get("d_x"), schema.get("d_u")
    if not isinstance(L, int) or L < 3:
        raise DataError(f"{where}: schema.L must be an integer >= 3, got {L!r}")
    if not 1 <= g["context"] < L:
        raise c.fail("context", f"must be in [1, L-1 = {L - 1}], got {g['context']}")
    if not isinstance(d_x, int) or d_x < 2 * max(g["k"]):
        raise DataError(f"{where}: schema.d_x ({d_x!r}) must hold 2 * max(generator.k) = {2 * max(g['k'])} states")
    if not isinstance(d_u, int) or d_u < max(max(g["d_u"]), 1):
        raise DataError(f"{where}: schema.d_u ({d_u!r}) must hold max(generator.d_u) = {max(g['d_u'])} inputs")
    return g

