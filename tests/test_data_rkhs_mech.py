"""The ``rkhs-mech`` corpus: second-order RKHS fields with stiffness, damping and an input gain.

What is checked: shapes and padding, the stored state orders (a rate column is the rate of its
position), the input effect, the stored simulator (one-step exact, the oracle exact on clean
windows), noise and quantization against the kept clean states, the divergence guard and its
count, determinism, and that every bad config value is an error naming its field.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynfm.data.builders import BuildContext, ShardSpec, get_builder
from dynfm.data.builders.rkhs import total_variation
from dynfm.data.builders.rkhs_mech import RKHSMechBuilder, input_effect
from dynfm.data.builders.rkhs_mech_config import validate_generator
from dynfm.data.trajectory import DataError
from dynfm.models.reference import Oracle
from dynfm.systems import rkhs as rkhs_sys
from dynfm.systems import simulator_from_params
from dynfm.systems.mech import MechField, rkhs_norms

REPO = Path(__file__).resolve().parents[1]
MECH = yaml.safe_load((REPO / "datasets" / "rkhs-mech" / "config.yaml").read_text())
CONTROL = yaml.safe_load((REPO / "datasets" / "rkhs-control" / "config.yaml").read_text())


def cfg_with(base: dict = MECH, **gen) -> dict:
    cfg = copy.deepcopy(base)
    cfg["generator"].update(batch=2048, **gen)
    return cfg


def shard(cfg: dict | None = None, n: int = 400, seed: int = 7):
    cfg = cfg or cfg_with()
    return get_builder(cfg["builder"]).build_shard(cfg, ShardSpec("train", 0, seed=seed, n=n), BuildContext(REPO))


@pytest.fixture(scope="module")
def data():
    return shard(n=600, seed=11)


def canonical(row_x: np.ndarray, p: dict) -> np.ndarray:
    """``[L, 2k]`` in the canonical order ``[q_1..q_k, q̇_1..q̇_k]`` from a stored row."""
    out = np.empty((row_x.shape[0], p["d_x"]))
    out[:, p["order"]] = row_x[:, : p["d_x"]]
    return out


def clean(data) -> np.ndarray:
    return data.columns["x_clean"].reshape(len(data), data.x.shape[1], -1)


def cols_of(data, rows: np.ndarray) -> dict:
    """The extra columns of some rows (arrays and lists alike)."""
    return {k: (v[rows] if isinstance(v, np.ndarray) else [v[i] for i in rows]) for k, v in data.columns.items()}


def test_shapes_padding_and_per_row_metadata(data) -> None:
    n = len(data)
    assert data.x.shape == (n, 64, 4) and data.u.shape == (n, 64, 2) and n == 600
    assert np.all(np.isfinite(data.x)) and np.all(np.isfinite(data.u))
    params = [json.loads(p) for p in data.params]
    d_x, d_u = data.columns["d_x"], data.columns["d_u"]
    assert set(d_x.tolist()) == {2, 4} and set(d_u.tolist()) == {0, 1, 2}
    for i, p in enumerate(params):
        assert p["kind"] == "rkhs-mech" and p["d_x"] == d_x[i] == 2 * p["k"] and p["d_u"] == d_u[i]
        assert np.all(data.x[i, :, d_x[i] :] == 0) and np.all(clean(data)[i, :, d_x[i] :] == 0)
        assert np.all(data.u[i, :, d_u[i] :] == 0)
        assert data.dt[i] == np.float32(p["dt"])  # the per-row sample time, exactly
        assert len(data.columns["f_support"][i]) == p["n_support"] * (2 * p["k"] + p["d_u"])
        assert len(data.columns["f_alpha"][i]) == p["k"] * p["n_support"]
    lo, hi = MECH["generator"]["dt"]
    assert data.dt.min() >= lo * (1 - 1e-6) and data.dt.max() <= hi * (1 + 1e-6)
    assert data.dt.min() < 0.015 and data.dt.max() > 0.04  # the range is covered, not a corner of it
    assert {p["input"] for p in params} == {"step", "pink", "feedback", "none"}
    assert all((p["input"] == "none") == (p["d_u"] == 0) for p in params)
    assert np.abs(data.u).max() <= MECH["generator"]["inputs"]["u_max"] + 1e-6
    modes = {m for p in params for m in p["modes"]}
    assert modes == {"stable", "unstable", "free"} and any(p["limit_cycle"] for p in params)


def test_state_orders_and_each_rate_column_is_the_rate_of_its_position(data) -> None:
    params = [json.loads(p) for p in data.params]
    kinds = {p["order_kind"] for p in params}
    assert kinds == {"blocked", "interleaved", "random"}
    seen_other = False
    xc = clean(data)
    for i, p in enumerate(params):
        k, order = p["k"], p["order"]
        assert sorted(order) == list(range(2 * k))
        if p["order_kind"] == "blocked":
            assert order == list(range(2 * k))  # [q1, q2, q1', q2'] as furuta-qube-hw
        if p["order_kind"] == "interleaved":
            assert order == ([0, 1] if k == 1 else [0, 2, 1, 3])  # [q1, q1', q2, q2'] as the cart-poles
        seen_other |= order not in ([0, 1], [0, 2, 1, 3], [0, 1, 2, 3])
        if max(p["mode_omega"]) * p["dt"] > 0.25 or p["limit_cycle"]:
            continue  # fast rows: a sample spans too much of a period for the finite-difference check
        # semi-implicit Euler: q advances by the mean rate over the sample, between v[t] and v[t+1]
        z = canonical(xc[i].astype(np.float64), p)
        q, v = z[:, :k], z[:, k:]
        dq = np.diff(q, axis=0) / p["dt"]
        vm = 0.5 * (v[1:] + v[:-1])
        scale = np.abs(v).max(axis=0) + 1e-9
        assert np.abs((dq - vm) / scale).max() < 0.35, (i, p["order"])
        # and no other column would pass as that rate
        if k == 2:
            wrong = 0.5 * (v[1:, ::-1] + v[:-1, ::-1])
            assert np.abs((dq - wrong) / scale[::-1]).max() > np.abs((dq - vm) / scale).max()
    assert seen_other, "no row in an order other than the evaluation sets' orders"


def test_stored_simulator_is_exact_and_reproduces_the_clean_trajectory(data) -> None:
    xc = clean(data)
    for i in range(0, len(data), 29):
        p = json.loads(data.params[i])
        d = p["d_x"]
        step = simulator_from_params(p, f_support=data.columns["f_support"][i], f_alpha=data.columns["f_alpha"][i])
        x, u = xc[i].astype(np.float64), data.u[i].astype(np.float64)
        scale = np.abs(x[:, :d]).max(axis=0)
        np.testing.assert_allclose(step(x[:-1], u[:-1])[:, :d] / scale, x[1:, :d] / scale, atol=2e-6)
        roll = [x[0:1]]
        for t in range(x.shape[0] - 1):
            roll.append(step(roll[-1], u[t : t + 1]))
        np.testing.assert_allclose(np.concatenate(roll)[:, :d] / scale, x[:, :d] / scale, atol=2e-3)


def test_norms_are_the_drawn_targets_in_units_of_omega_squared(data) -> None:
    for i in range(0, len(data), 37):
        p = json.loads(data.params[i])
        k, d_in, n = p["k"], p["d_in"], p["n_support"]
        sup = np.asarray(data.columns["f_support"][i], np.float64).reshape(1, n, d_in)
        alp = np.asarray(data.columns["f_alpha"][i], np.float64).reshape(1, k, n)
        ell = np.array([p["lengthscale"]])
        ref = rkhs_sys.rkhs_norms(sup, alp, ell, p["sigma2"])[0]  # the RKHS corpora's implementation
        np.testing.assert_allclose(rkhs_norms(sup, alp, ell, p["sigma2"])[0], ref, rtol=1e-10)
        np.testing.assert_allclose(ref, np.asarray(p["norm_rel"]) * p["omega"] ** 2, rtol=2e-3)
        K = np.asarray(p["stiffness"])
        eig = np.sort(np.linalg.eigvalsh(K))
        sign = {"stable": 1, "unstable": -1, "free": 0}
        want = np.sort([sign[m] * w**2 for m, w in zip(p["modes"], p["mode_omega"], strict=True)])
        np.testing.assert_allclose(eig, want, rtol=1e-4, atol=1e-4 * p["omega"] ** 2)


def test_inputs_matter(data) -> None:
    """Flipping the future inputs moves the trajectory by more than its own spread (median row)."""
    rows = np.flatnonzero(data.columns["d_u"] > 0)[:150]
    eff = input_effect(clean(data)[rows], data.u[rows], [data.params[i] for i in rows], cols_of(data, rows))
    assert np.median(eff) > 0.3 and np.mean(eff > 0.05) > 0.8
    none = np.flatnonzero(data.columns["d_u"] == 0)[:5]
    eff0 = input_effect(clean(data)[none], data.u[none], [data.params[i] for i in none], cols_of(data, none))
    assert np.all(eff0 == 0)
    # rkhs-control, where u enters only through a kernel term, is the contrast this corpus is built against
    ctrl_cfg = copy.deepcopy(CONTROL)
    ctrl_cfg["generator"]["batch"] = 512
    ctrl = get_builder("rkhs").build_shard(ctrl_cfg, ShardSpec("train", 0, seed=3, n=100), BuildContext(REPO))
    eff_c = input_effect(ctrl.x, ctrl.u, ctrl.params, ctrl.columns)
    assert np.median(eff) > 10 * np.median(eff_c)


def test_oracle_is_exact_on_clean_windows(data) -> None:
    """Exact up to float32 rounding of the generator, which unstable rows amplify over 32 steps."""
    c, m = 32, 32
    xc = clean(data)
    noiseless = np.flatnonzero((data.columns["noise_std"].max(1) == 0) & (data.columns["quant_step"].max(1) == 0))
    noisy = np.flatnonzero(data.columns["noise_std"].max(1) > 0)
    assert noiseless.size > 50 and noisy.size > 50
    extra = {k: data.columns[k] for k in ("f_support", "f_alpha", "d_x")}
    for rows, x in ((noiseless[:120], data.x), (noisy[:120], xc)):
        ex = {k: [v[i] for i in rows] for k, v in extra.items()}
        pred = Oracle().predict(x[rows, :c], data.u[rows, :c], data.u[rows, c : c + m],
                                params=[data.params[i] for i in rows], extra=ex)
        truth = x[rows, c : c + m]
        var = x[rows].var(axis=1, keepdims=True) + 1e-12
        err = ((pred - truth) ** 2 / var).mean(axis=(1, 2))
        assert np.median(err) < 1e-10 and err.mean() < 1e-5
    # on the stored noisy states the oracle is only as good as its noisy starting state
    rows = noisy[:120]
    ex = {k: [v[i] for i in rows] for k, v in extra.items()}
    pred = Oracle().predict(data.x[rows, :c], data.u[rows, :c], data.u[rows, c : c + m],
                            params=[data.params[i] for i in rows], extra=ex)
    assert float(((pred - data.x[rows, c : c + m]) ** 2).mean()) > 0


def test_noise_and_quantization_against_the_clean_states(data) -> None:
    xc = clean(data)
    ns, qs = data.columns["noise_std"], data.columns["quant_step"]
    for i in range(len(data)):
        p = json.loads(data.params[i])
        d, k = p["d_x"], p["k"]
        if ns[i].max() == 0 and qs[i].max() == 0:
            assert np.array_equal(data.x[i], xc[i]) and p["noise_rel"] == 0 and p["quant_rel"] == 0
            continue
        rate_cols = [j for j, o in enumerate(p["order"]) if o >= k]
        pos_cols = [j for j, o in enumerate(p["order"]) if o < k]
        assert np.all(qs[i, rate_cols] == 0)  # rates are never quantized
        for j in pos_cols:
            if qs[i, j] > 0:
                ratio = data.x[i, :, j].astype(np.float64) / qs[i, j]
                assert np.abs(ratio - np.round(ratio)).max() < 2e-3  # a multiple of the step
        if ns[i].max() > 0 and qs[i].max() == 0:
            resid = (data.x[i, :, :d] - xc[i, :, :d]).std(axis=0)
            assert np.all(resid > 0.4 * ns[i, :d]) and np.all(resid < 1.8 * ns[i, :d])
        np.testing.assert_allclose(ns[i, :d], p["noise_rel"] * xc[i, :, :d].std(axis=0), rtol=1e-4, atol=1e-12)


def test_tv_selection_and_guard_on_the_scale_free_state(data) -> None:
    g = validate_generator(MECH)
    xc = clean(data)
    for i in range(len(data)):
        p = json.loads(data.params[i])
        z = canonical(xc[i].astype(np.float64), p)
        z[:, p["k"] :] /= p["omega"]
        assert np.abs(z).max() <= g["x_guard"]
        tv = total_variation(z[None])[0]
        assert g["tv_min"] - 1e-3 <= tv <= g["tv_max"] + 1e-3
        np.testing.assert_allclose(tv, p["tv"], rtol=1e-4)
        c = g["context"]
        assert abs(total_variation(z[None, :c])[0] - total_variation(z[None, c:])[0]) <= g["tv_delta"] + 1e-3


def test_diverging_trajectories_are_dropped_and_counted() -> None:
    cfg = cfg_with(modes={"stable": 0.0, "unstable": 1.0, "free": 0.0}, omega=[6.0, 12.0], dt=[0.04, 0.05])
    out = shard(cfg, n=100, seed=3)
    assert out.counts["diverged"] > 0.3 * out.counts["candidates"]
    g = validate_generator(cfg)
    xc = clean(out)
    for i in range(len(out)):
        p = json.loads(out.params[i])
        z = canonical(xc[i].astype(np.float64), p)
        z[:, p["k"] :] /= p["omega"]
        assert np.all(np.isfinite(z)) and np.abs(z).max() <= g["x_guard"]
    everything_diverges = cfg_with(x_guard=1e-3, max_attempts_factor=2)
    with pytest.raises(DataError, match=r"passed the selection.*diverged"):
        shard(everything_diverges, n=50)


def test_same_seed_same_rows_other_seed_other_rows() -> None:
    a, b, c = shard(n=150, seed=5), shard(n=150, seed=5), shard(n=150, seed=6)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u) and a.params == b.params
    assert np.array_equal(a.columns["x_clean"], b.columns["x_clean"]) and a.counts == b.counts
    assert all(np.array_equal(s, t) for s, t in zip(a.columns["f_support"], b.columns["f_support"], strict=True))
    assert not np.array_equal(a.x, c.x)


def test_plan_gives_every_split_its_own_seeded_shards() -> None:
    cfg = copy.deepcopy(MECH)
    cfg.update(splits={"train": 5000, "val": 100, "test": 100}, shard_size=2000)
    specs = RKHSMechBuilder().plan(cfg, BuildContext(REPO))
    assert [(s.split, s.n) for s in specs] == [("train", 2000), ("train", 2000), ("train", 1000), ("val", 100),
                                               ("test", 100)]
    assert len({s.seed for s in specs}) == len(specs)


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("dt", [0.05, 0.01], r"generator\.dt range .* inverted"),
        ("dt", [0.0, 0.05], r"generator\.dt"),
        ("dt", -0.02, r"generator\.dt"),
        ("dt", [], r"generator\.dt .*empty"),
        ("substeps", 0, r"generator\.substeps"),
        ("substeps", 1.5, r"generator\.substeps"),
        ("omega", [12.0, 1.0], r"generator\.omega"),
        ("zeta", [-0.1, 0.5], r"generator\.zeta"),
        ("k", [], r"generator\.k"),
        ("k", [3], r"generator\.k"),
        ("d_u", [0, 3], r"generator\.d_u"),
        ("k_weights", [1.0], r"generator\.k_weights"),
        ("modes", {"stable": 0, "unstable": 0, "free": 0}, r"generator\.modes"),
        ("modes", {"stable": 1, "wobbly": 1}, r"generator\.modes .*wobbly"),
        ("order", {"blocked": 1, "sideways": 1}, r"generator\.order"),
        ("tv_min", 40.0, r"generator\.tv_min"),
        ("x_guard", 0.0, r"generator\.x_guard"),
        ("context", 64, r"generator\.context"),
    ],
)
def test_bad_generator_value_names_the_field(field: str, value, needle: str) -> None:
    cfg = cfg_with()
    cfg["generator"][field] = value
    with pytest.raises(DataError, match=needle) as err:
        validate_generator(cfg)
    assert "datasets/rkhs-mech/config.yaml" in str(err.value)


@pytest.mark.parametrize(
    ("section", "field", "value", "needle"),
    [
        ("inputs", "kinds", {"step": 1, "chirp": 1}, r"generator\.inputs\.kinds .*chirp"),
        ("inputs", "pink_std", [0.6, 0.2], r"generator\.inputs\.pink_std .*inverted"),
        ("inputs", "step_switches", [4, 1], r"generator\.inputs\.step_switches .*inverted"),
        ("inputs", "u_max", -1.0, r"generator\.inputs\.u_max"),
        ("noise", "std", [-0.01, 0.05], r"generator\.noise\.std"),
        ("noise", "quant", [0.02, 0.001], r"generator\.noise\.quant .*inverted"),
        ("noise", "p", 1.5, r"generator\.noise\.p"),
        ("rkhs", "lengthscale", [2.0, 0.8], r"generator\.rkhs\.lengthscale .*inverted"),
        ("rkhs", "n_support", 0, r"generator\.rkhs\.n_support"),
        ("limit_cycle", "mu", [], r"generator\.limit_cycle\.mu"),
    ],
)
def test_bad_nested_value_names_the_field(section: str, field: str, value, needle: str) -> None:
    cfg = cfg_with()
    cfg["generator"][section][field] = value
    with pytest.raises(DataError, match=needle):
        validate_generator(cfg)


def test_missing_field_and_small_schema_are_named() -> None:
    cfg = cfg_with()
    del cfg["generator"]["substeps"]
    with pytest.raises(DataError, match="substeps"):
        validate_generator(cfg)
    cfg = cfg_with()
    cfg["schema"]["d_u"] = 1
    with pytest.raises(DataError, match=r"schema\.d_u"):
        validate_generator(cfg)


def test_mech_field_rejects_bad_substeps_and_support() -> None:
    kw = dict(k=1, d_u=0, dt=np.array([0.02]), omega=np.array([2.0]), stiffness=np.ones((1, 1, 1)),
              damping=np.zeros((1, 1, 1)), damping_q2=np.zeros((1, 1)), input_gain=np.zeros((1, 1, 0)),
              support=np.zeros((1, 4, 2)), alpha=np.zeros((1, 1, 4)), lengthscale=np.array([1.0]), sigma2=1.0)
    MechField(substeps=1, **kw)
    with pytest.raises(ValueError, match="substeps"):
        MechField(substeps=0, **kw)
    with pytest.raises(ValueError, match="support"):
        MechField(substeps=1, **{**kw, "support": np.zeros((1, 4, 3))})


def test_undamped_oscillator_keeps_its_energy() -> None:
    """Symplectic Euler: a pure spring neither gains nor loses energy over many periods."""
    w = 5.0
    f = MechField(k=1, d_u=0, dt=np.array([0.02]), substeps=2, omega=np.array([w]), stiffness=np.full((1, 1, 1), w**2),
                  damping=np.zeros((1, 1, 1)), damping_q2=np.zeros((1, 1)), input_gain=np.zeros((1, 1, 0)),
                  support=np.zeros((1, 2, 2)), alpha=np.zeros((1, 1, 2)), lengthscale=np.array([1.0]), sigma2=1.0,
                  dtype=np.float64)
    q, v = [np.array([1.0])], [np.array([0.0])]
    energies = []
    for _ in range(2000):  # 2000 samples = 32 periods
        q, v = f.advance(q, v, [])
        energies.append(0.5 * v[0][0] ** 2 + 0.5 * w**2 * q[0][0] ** 2)
    assert max(energies) / min(energies) < 1.15  # bounded oscillation of O(ωh), no drift
    qe, ve, h = 1.0, 0.0, 0.01  # explicit Euler at the same step: the energy grows without bound
    for _ in range(4000):
        qe, ve = qe + h * ve, ve - h * w**2 * qe
    assert (0.5 * ve**2 + 0.5 * w**2 * qe**2) / energies[0] > 2.0


def test_small_preset_rebuilds_its_published_manifest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The full corpus's first shard is checked in test_published_versions; the small preset whole, here.

    In a fresh cache, so that no earlier build can stand in for this one."""
    from dynfm.data.api import load_dataset
    from dynfm.data.build import build_dataset
    from dynfm.data.manifest import Manifest
    from dynfm.data.registry import resolve

    monkeypatch.setenv("DYNFM_HOME", str(tmp_path / "home"))
    d = resolve("rkhs-mech")
    built = build_dataset("rkhs-mech", preset="small", progress=False)
    published = Manifest.load(d.folder / d.version / "presets" / "small" / "manifest.json")
    assert [f["sha256"] for f in built.data["files"]] == [f["sha256"] for f in published.data["files"]]
    assert built.sha256 == published.sha256
    assert built.data["summary"]["counts"]["diverged"] > 0  # dropped trajectories are counted in the manifest
    ts = load_dataset("rkhs-mech", split="test", preset="small")
    assert ts.x.shape == (500, 64, 4) and ts.u.shape == (500, 64, 2)
    assert np.stack(ts.extra["x_clean"]).shape == (500, 256) and set(ts.extra["d_u"].tolist()) == {0, 1, 2}


def test_vector_field_plot_refuses_the_second_order_corpus_by_name(tmp_path) -> None:
    from dynfm.plots.vector_field import plot_vector_fields

    with pytest.raises(ValueError, match="first-order RKHS corpora .* builder is 'rkhs-mech'"):
        plot_vector_fields("rkhs-mech@v1", tmp_path / "vf.png")
    assert not (tmp_path / "vf.png").exists()
