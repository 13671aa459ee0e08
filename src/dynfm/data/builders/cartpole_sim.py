"""Builder ``cartpole-sim``: simulated cart-pole windows (``cartpole-fixed-zero``, ``cartpole-random-pink``).

The ``generator`` section of ``config.yaml`` says everything that decides the rows, so a version
pins them:

```yaml
generator:
  dt: 0.02            # sample time (s)
  substeps: 4         # RK4 steps per sample time (pinned: part of the version)
  params:             # each physical parameter: a number (fixed) or [low, high] (uniform per trajectory)
    m_cart: 1.0
    m_pole: 0.1
    l: 0.5            # half-length of the pole (uniform rod)
    g: 9.8
    b_cart: 0.0       # viscous cart friction (N s/m)
    b_pole: 0.0       # viscous pivot friction (N m s/rad)
  x0:                 # initial state, uniform per component in [low, high]
    x: [-0.05, 0.05]
    x_dot: [-0.05, 0.05]
    theta: [-0.05, 0.05]
    theta_dot: [-0.05, 0.05]
  action:
    kind: zero        # or: pink
    std: [1.0, 5.0]   # pink only: std (N) of the unclipped force, number or [low, high] per trajectory
    clip: 10.0        # pink only: force clipped to [-clip, clip] N
```

Everything is vectorized over the trajectories of a shard: one RK4 pass simulates all of them,
each with its own parameters (arrays of shape ``[n]``).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from dynfm.data.builders import SPLITS, BuildContext, ShardData, ShardSpec, as_range, register_builder
from dynfm.data.trajectory import DataError
from dynfm.systems import cartpole
from dynfm.systems.noise import pink_noise

_X0_NAMES = cartpole.STATE_NAMES


def _range(value: Any, field: str) -> tuple[float, float]:
    return as_range(value, field)


def parse_generator(cfg: dict[str, Any]) -> dict[str, Any]:
    """Validate the generator section; returns it with defaults filled in and ranges as tuples."""
    gen = cfg.get("generator")
    if not isinstance(gen, dict):
        raise DataError(f"config {cfg.get('id', '?')}: missing 'generator' section")
    known = {"dt", "substeps", "params", "x0", "action"}
    unknown = set(gen) - known
    if unknown:
        raise DataError(f"config generator: unknown field(s) {sorted(unknown)}; known: {sorted(known)}")
    dt = gen.get("dt", cartpole.DEFAULTS["dt"])
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or dt <= 0:
        raise DataError(f"config generator.dt: must be a positive number, got {dt!r}")
    substeps = gen.get("substeps", cartpole.DEFAULTS["substeps"])
    if not isinstance(substeps, int) or isinstance(substeps, bool) or substeps < 1:
        raise DataError(f"config generator.substeps: must be an integer >= 1, got {substeps!r}")
    params_in = gen.get("params", {}) or {}
    if not isinstance(params_in, dict):
        raise DataError("config generator.params: must be a mapping of parameter name to value")
    bad = set(params_in) - set(cartpole.PHYSICAL)
    if bad:
        known = list(cartpole.PHYSICAL)
        raise DataError(f"config generator.params: unknown parameter(s) {sorted(bad)}; known: {known}")
    params = {k: _range(params_in.get(k, cartpole.DEFAULTS[k]), f"params.{k}") for k in cartpole.PHYSICAL}
    for k in ("m_cart", "m_pole", "l"):
        if params[k][0] <= 0:
            raise DataError(f"config generator.params.{k}: must be > 0, got {params[k]}")
    for k in ("b_cart", "b_pole"):
        if params[k][0] < 0:
            raise DataError(f"config generator.params.{k}: must be >= 0, got {params[k]}")
    x0_in = gen.get("x0", {}) or {}
    if not isinstance(x0_in, dict) or set(x0_in) - set(_X0_NAMES):
        raise DataError(f"config generator.x0: a mapping with keys among {list(_X0_NAMES)}, got {x0_in!r}")
    x0 = {k: _range(x0_in.get(k, [-0.05, 0.05]), f"x0.{k}") for k in _X0_NAMES}
    act_in = gen.get("action", {"kind": "zero"}) or {"kind": "zero"}
    kind = act_in.get("kind")
    if kind not in ("zero", "pink"):
        raise DataError(f"config generator.action.kind: 'zero' or 'pink', got {kind!r}")
    action: dict[str, Any] = {"kind": kind}
    if kind == "pink":
        action["std"] = _range(act_in.get("std", 1.0), "action.std")
        clip = act_in.get("clip", cartpole.DEFAULTS["force_max"])
        if not isinstance(clip, (int, float)) or isinstance(clip, bool) or clip <= 0:
            raise DataError(f"config generator.action.clip: must be a positive number, got {clip!r}")
        action["clip"] = float(clip)
        if action["std"][0] < 0:
            raise DataError(f"config generator.action.std: must be >= 0, got {action['std']}")
    return {"dt": float(dt), "substeps": substeps, "params": params, "x0": x0, "action": action}


def _draw(rng: np.random.Generator, rng_range: tuple[float, float], n: int) -> np.ndarray:
    lo, hi = rng_range
    return np.full(n, lo) if lo == hi else rng.uniform(lo, hi, n)


def simulate_windows(gen: dict[str, Any], n: int, length: int, seed: int) -> ShardData:
    """``n`` windows of ``length`` steps from ``seed``: the whole shard in one vectorized pass."""
    rng = np.random.default_rng(seed)
    # Draw order is fixed (params, x0, action) so a seed always means the same rows.
    pvals = {k: _draw(rng, gen["params"][k], n) for k in cartpole.PHYSICAL}
    x0 = np.stack([_draw(rng, gen["x0"][k], n) for k in _X0_NAMES], axis=1)
    act = gen["action"]
    if act["kind"] == "pink":
        std = _draw(rng, act["std"], n)
        u = np.clip(pink_noise(rng, n, length) * std[:, None], -act["clip"], act["clip"])
    else:
        std = np.zeros(n)
        u = np.zeros((n, length))
    p = cartpole.CartPoleParams(**pvals)
    x = cartpole.simulate(x0, u, p, gen["dt"], gen["substeps"])
    if not np.all(np.isfinite(x)):
        raise DataError("cartpole-sim: simulation produced non-finite states; narrow the parameter ranges")
    base = {"kind": "cartpole", "dt": gen["dt"], "substeps": gen["substeps"], "integrator": "rk4"}
    if act["kind"] == "pink":
        base["force_clip"] = act["clip"]
    params = []
    for i in range(n):
        d = dict(base)
        for k in cartpole.PHYSICAL:
            d[k] = round(float(pvals[k][i]), 9)
        if act["kind"] == "pink":
            d["force_std"] = round(float(std[i]), 9)
        params.append(json.dumps(d, sort_keys=True))
    # The stored params are rounded to 9 digits; the simulation used the exact draws. The
    # difference (< 1e-9 relative) is far below float32 storage precision.
    return ShardData(
        x=x.astype(np.float32),
        u=u[:, :, None].astype(np.float32),
        dt=np.full(n, gen["dt"], dtype=np.float32),
        params=params,
        counts={"trajectories": n},
    )


def shard_seed(seed: int, split: str, index: int) -> int:
    """A 63-bit seed per (dataset seed, split, shard index): shards are independent streams."""
    ss = np.random.SeedSequence([int(seed), SPLITS.index(split) if split in SPLITS else 99, int(index)])
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def plan_generated(cfg: dict[str, Any]) -> list[ShardSpec]:
    """Shards of at most ``shard_size`` rows for each split in ``cfg['splits']`` (train, val, test)."""
    splits = cfg.get("splits")
    if not isinstance(splits, dict) or not splits:
        raise DataError(f"config {cfg.get('id', '?')}: 'splits' must map split name to row count")
    shard_size = cfg.get("shard_size", 5000)
    if not isinstance(shard_size, int) or shard_size < 1:
        raise DataError(f"config shard_size: must be a positive integer, got {shard_size!r}")
    seed = cfg.get("seed", 0)
    if not isinstance(seed, int):
        raise DataError(f"config seed: must be an integer, got {seed!r}")
    specs: list[ShardSpec] = []
    for split in SPLITS:
        if split not in splits:
            continue
        total = splits[split]
        if not isinstance(total, int) or total < 0:
            raise DataError(f"config splits.{split}: must be a non-negative integer, got {total!r}")
        for index, start in enumerate(range(0, total, shard_size)):
            n = min(shard_size, total - start)
            specs.append(ShardSpec(split=split, index=index, seed=shard_seed(seed, split, index), n=n))
    unknown = set(splits) - set(SPLITS)
    if unknown:
        raise DataError(f"config splits: unknown split(s) {sorted(unknown)}; known: {list(SPLITS)}")
    return specs


def _length(cfg: dict[str, Any]) -> int:
    schema = cfg.get("schema") or {}
    length = schema.get("L", 64)
    if not isinstance(length, int) or length < 2:
        raise DataError(f"config schema.L: must be an integer >= 2, got {length!r}")
    if schema.get("d_x", 4) != 4 or schema.get("d_u", 1) != 1:
        raise DataError("config schema: the cart-pole has d_x = 4 and d_u = 1")
    return length


@register_builder("cartpole-sim")
class CartPoleSimBuilder:
    """Simulated cart-pole windows; see the module docstring for the generator section."""

    def plan(self, cfg: dict[str, Any], ctx: BuildContext) -> list[ShardSpec]:
        parse_generator(cfg)
        _length(cfg)
        return plan_generated(cfg)

    def build_shard(self, cfg: dict[str, Any], spec: ShardSpec, ctx: BuildContext) -> ShardData:
        gen = parse_generator(cfg)
        if spec.n is None:
            raise DataError(f"cartpole-sim: shard {spec.key} has no row count")
        data = simulate_windows(gen, spec.n, _length(cfg), spec.seed)
        if ctx.progress is not None:
            ctx.progress(spec.n)
        return data
