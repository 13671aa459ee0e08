"""The ``cartpole-sim`` builder: definitions, determinism, stored params reproduce the rows, card plot."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.data.builders import BuildContext, ShardSpec, get_builder
from dynfm.data.builders.cartpole_sim import parse_generator, plan_generated
from dynfm.data.trajectory import DataError, TrajectorySet
from dynfm.systems import cartpole

REPO = Path(__file__).resolve().parents[1]


def load_cfg(name: str, preset: str | None = "small") -> dict:
    from dynfm.data.registry import deep_merge

    cfg = yaml.safe_load((REPO / "datasets" / name / "config.yaml").read_text())
    if preset:
        cfg = deep_merge({k: v for k, v in cfg.items() if k != "presets"}, cfg["presets"][preset])
    return cfg


@pytest.fixture
def ctx(tmp_path: Path) -> BuildContext:
    return BuildContext(cache_dir=tmp_path)


def test_plan_sizes_and_seeds() -> None:
    cfg = load_cfg("cartpole-random-pink", preset=None)
    specs = plan_generated(cfg)
    per = {}
    for s in specs:
        per[s.split] = per.get(s.split, 0) + s.n
    assert per == {"train": 20000, "val": 2000, "test": 2000}
    assert len({s.seed for s in specs}) == len(specs)  # independent streams
    assert [s.split for s in specs] == sorted((s.split for s in specs), key=["train", "val", "test"].index)


@pytest.mark.parametrize("name", ["cartpole-fixed-zero", "cartpole-random-pink"])
def test_stored_params_reproduce_the_rows(name: str, ctx: BuildContext) -> None:
    """Re-simulating from a row's params (via the registered simulator) gives its stored states."""
    from dynfm.systems import simulator_from_params

    cfg = load_cfg(name)
    b = get_builder("cartpole-sim")
    spec = b.plan(cfg, ctx)[0]
    d = b.build_shard(cfg, ShardSpec(spec.split, spec.index, spec.seed, n=20), ctx)
    assert d.x.shape == (20, 64, 4) and d.u.shape == (20, 64, 1) and d.x.dtype == np.float32
    for i in range(0, 20, 5):
        p = json.loads(d.params[i])
        assert p["kind"] == "cartpole" and p["dt"] == 0.02 and p["substeps"] == 4
        step = simulator_from_params(d.params[i])
        x = d.x[i, 0:1].astype(np.float64)
        for k in range(63):
            x = step(x, d.u[i, k : k + 1].astype(np.float64))
            # restarting from the stored float32 state every 8 steps keeps the comparison local
            if k % 8 == 7:
                np.testing.assert_allclose(x[0], d.x[i, k + 1], rtol=1e-4, atol=1e-4)
                x = d.x[i, k + 1 : k + 2].astype(np.float64)


def test_fixed_zero_is_gymnasium_falling_freely(ctx: BuildContext) -> None:
    cfg = load_cfg("cartpole-fixed-zero")
    b = get_builder("cartpole-sim")
    d = b.build_shard(cfg, b.plan(cfg, ctx)[0], ctx)
    assert np.all(d.u == 0)
    assert np.all(np.abs(d.x[:, 0]) <= 0.05)
    p = json.loads(d.params[0])
    for k in ("m_cart", "m_pole", "l", "g"):
        assert p[k] == cartpole.DEFAULTS[k]
    assert p["b_cart"] == 0 and p["b_pole"] == 0
    assert len(set(d.params)) == 1  # fixed parameters
    # falling freely: by the end of the window most poles are far from upright
    # (theta grows like exp(3.97 t) near upright; a few start with theta_dot against theta)
    assert np.mean(np.abs(d.x[:, -1, 2]) > 0.5) > 0.75
    assert np.median(np.abs(d.x[:, -1, 2])) > 1.0


def test_random_pink_params_in_ranges_and_force_clipped(ctx: BuildContext) -> None:
    cfg = load_cfg("cartpole-random-pink")
    gen = cfg["generator"]
    b = get_builder("cartpole-sim")
    d = b.build_shard(cfg, b.plan(cfg, ctx)[0], ctx)
    ps = [json.loads(s) for s in d.params]
    for k, rng in gen["params"].items():
        vals = np.array([p[k] for p in ps])
        if isinstance(rng, list):
            assert vals.min() >= rng[0] and vals.max() <= rng[1]
            assert vals.std() > 0.2 * (rng[1] - rng[0]) / np.sqrt(12)  # actually randomized
        else:
            assert np.all(vals == rng)
    assert np.abs(d.u).max() <= gen["action"]["clip"]
    assert all(p["force_clip"] == gen["action"]["clip"] for p in ps)
    std = np.array([p["force_std"] for p in ps])
    assert std.min() >= gen["action"]["std"][0] and std.max() <= gen["action"]["std"][1]


def test_same_seed_same_rows_other_shard_other_rows(ctx: BuildContext) -> None:
    cfg = load_cfg("cartpole-random-pink")
    b = get_builder("cartpole-sim")
    s0, s1 = b.plan(cfg, ctx)[:2]
    a = b.build_shard(cfg, s0, ctx)
    again = b.build_shard(copy.deepcopy(cfg), s0, ctx)
    other = b.build_shard(cfg, s1, ctx)
    np.testing.assert_array_equal(a.x, again.x)
    assert a.params == again.params
    assert not np.allclose(a.x[: len(other)], other.x[: len(a)])


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"substeps": 0}, "generator.substeps"),
        ({"dt": -1}, "generator.dt"),
        ({"params": {"m_pole": [0.5, 0.1]}}, "generator.params.m_pole"),
        ({"params": {"mass": 1.0}}, "generator.params"),
        ({"params": {"l": 0.0}}, "generator.params.l"),
        ({"action": {"kind": "brown"}}, "generator.action.kind"),
        ({"action": {"kind": "pink", "clip": -1}}, "generator.action.clip"),
        ({"x0": {"phi": [0, 1]}}, "generator.x0"),
        ({"friction": 1}, "generator"),
    ],
)
def test_bad_generator_fields_are_named(patch: dict, field: str) -> None:
    from dynfm.data.registry import deep_merge

    cfg = load_cfg("cartpole-random-pink")
    cfg["generator"] = deep_merge(cfg["generator"], patch)
    with pytest.raises(DataError, match=field.replace(".", r"\.")):
        parse_generator(cfg)


def test_plot_trajectories_writes_a_png(tmp_path: Path) -> None:
    from dynfm.plots.trajectory import plot_trajectories

    rng = np.random.default_rng(0)
    ts = TrajectorySet.from_arrays(rng.normal(size=(6, 64, 4)), rng.normal(size=(6, 64, 1)), 0.02,
                                   meta={"schema": {"state_names": list(cartpole.STATE_NAMES)}})
    out = tmp_path / "t.png"
    plot_trajectories(ts, n=3, out=out)
    assert out.stat().st_size > 5000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
