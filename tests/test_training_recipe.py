"""The second recipe: residual head, level/scale inputs, grown warm starts, step budgets, loss units,
final validation at any stop, fit records, and the paper's baselines (lr-paper, fnn-paper)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from dynfm.models.fnn import FNN, FNNPaper
from dynfm.models.foundation import FMFinetuned
from dynfm.models.linear import LinearRegressionPaper
from dynfm.models.small_transformer import SmallTransformer
from dynfm.networks import model_folder as ckpt
from dynfm.networks.transformer import (
    DynTransformer,
    TransformerConfig,
    build_features,
    forecast,
    forecast_autoregressive,
)
from dynfm.training.config import TrainConfig, lr_at, warmup_of
from dynfm.training.step import TrainingData, patch_loss, sample_batch, training_loss
from dynfm.training.synthetic import damped_oscillators
from dynfm.training.trainer import train

TINY = TransformerConfig(d_model=16, n_layers=2, n_heads=2, d_ff=32)
TINY_R2 = TransformerConfig(d_model=16, n_layers=2, n_heads=2, d_ff=32, residual=True, level_scale=True)


@pytest.fixture(scope="module")
def data():
    train = damped_oscillators(48, 64, d_x=2, driven=True, seed=0)
    return train, damped_oscillators(12, 64, d_x=2, driven=True, seed=1)


def _windows(n: int = 6, c: int = 16, m: int = 8, seed: int = 0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n, c, 2)).astype(np.float32) * 3 + 5
    u = rng.normal(size=(n, c, 1)).astype(np.float32)
    uf = rng.normal(size=(n, m, 1)).astype(np.float32)
    return torch.from_numpy(x), torch.from_numpy(u), torch.from_numpy(uf)


# ----------------------------------------------------------------------------- configuration


def test_an_old_config_loads_with_the_first_recipe_and_unknown_options_are_named() -> None:
    old = {k: v for k, v in TINY.to_dict().items() if k not in ("residual", "level_scale")}
    cfg = TransformerConfig.from_dict(old)
    assert cfg.residual is False and cfg.level_scale is False
    with pytest.raises(ValueError, match="unknown keys \\['residul'\\]"):
        TransformerConfig.from_dict({**TINY.to_dict(), "residul": True})
    with pytest.raises(ValueError, match="missing keys \\['d_model'\\]"):
        TransformerConfig.from_dict({k: v for k, v in old.items() if k != "d_model"})
    with pytest.raises(ValueError, match="residual must be true or false"):
        TransformerConfig(residual=1)  # type: ignore[arg-type]


def test_shipped_first_recipe_checkpoint_loads_unchanged(tmp_path: Path) -> None:
    model = DynTransformer(TINY)
    cfg = TINY.to_dict()
    legacy = {k: v for k, v in cfg.items() if k not in ("residual", "level_scale")}
    ckpt.save_model(tmp_path, model.state_dict(), legacy)
    again = DynTransformer(TransformerConfig.from_dict(legacy))
    ckpt.load_model_state(tmp_path, again, expected_config=again.cfg.to_dict())
    for k, v in model.state_dict().items():
        assert torch.equal(v, again.state_dict()[k])


# ----------------------------------------------------------------------------- the head and inputs


def test_residual_head_with_a_zero_output_is_persistence() -> None:
    torch.manual_seed(0)
    model = DynTransformer(TINY_R2).eval()
    with torch.no_grad():
        for p in model.head.parameters():
            p.zero_()
    x, u, uf = _windows()
    pred = forecast(model, x, u, uf)
    assert torch.allclose(pred, x[:, -1:].expand_as(pred), atol=1e-5)
    # the first recipe's zero head predicts the context mean instead
    plain = DynTransformer(TINY).eval()
    with torch.no_grad():
        for p in plain.head.parameters():
            p.zero_()
    assert torch.allclose(forecast(plain, x, u, uf), x.mean(1, keepdim=True).expand_as(pred), atol=1e-4)


def test_residual_anchor_skips_masked_context_states() -> None:
    torch.manual_seed(0)
    model = DynTransformer(TINY_R2).eval()
    with torch.no_grad():
        for p in model.head.parameters():
            p.zero_()
    x = torch.arange(12, dtype=torch.float32).reshape(1, 12, 1).repeat(1, 1, 2)
    u = torch.zeros(1, 12, 1)
    mask = torch.zeros(1, 12, dtype=torch.bool)
    mask[0, 7] = True  # context step 7 hidden: position 7 must anchor on step 6
    win = build_features(x, u, 8, TINY_R2, state_mask=mask)
    out = model(win.feats)[0, :, 0, 0]
    assert torch.allclose(out[7], win.x_norm[0, 6, 0]) and torch.allclose(out[6], win.x_norm[0, 6, 0])
    assert torch.allclose(out[10], win.x_norm[0, 6, 0])  # horizon positions: the last observed state


def test_level_scale_gives_the_network_what_the_normalization_divides_out() -> None:
    torch.manual_seed(0)
    x, u, uf = _windows()
    r1 = DynTransformer(TINY).eval()
    shifted = x * 2.0 + 7.0
    p1, p1s = forecast(r1, x, u, uf), forecast(r1, shifted, u, uf)
    # first recipe: x' = a·x + b is undone exactly by the per-window normalization
    assert torch.allclose(p1s, p1 * 2.0 + 7.0, atol=1e-3)
    r2 = DynTransformer(TINY_R2).eval()
    p2, p2s = forecast(r2, x, u, uf), forecast(r2, shifted, u, uf)
    assert not torch.allclose(p2s, p2 * 2.0 + 7.0, atol=1e-3)


def test_grown_network_computes_what_the_old_one_did() -> None:
    torch.manual_seed(0)
    old = DynTransformer(TINY).eval()
    grown_cfg = TransformerConfig(**{**TINY.to_dict(), "level_scale": True})
    grown = DynTransformer(grown_cfg).eval()
    grown.load_grown(old.state_dict(), TINY)
    x, u, uf = _windows()
    assert torch.allclose(forecast(grown, x, u, uf), forecast(old, x, u, uf), atol=1e-5)
    other = DynTransformer(TransformerConfig(d_model=16, n_layers=3, n_heads=2, d_ff=32, level_scale=True))
    with pytest.raises(ValueError, match="n_layers"):
        other.load_grown(old.state_dict(), TINY)


def test_context_fit_is_causal_reads_the_inputs_and_grows_from_the_second_recipe() -> None:
    """The in-context least-squares feature: fitted on context pairs only (horizon states cannot
    reach it), driven by the horizon's inputs (flipping them moves the feature), one-step exact on
    a linear system; a second-recipe network grown with it computes what it did before."""
    torch.manual_seed(0)
    fit_cfg = TransformerConfig(**{**TINY_R2.to_dict(), "context_fit": True})
    d = damped_oscillators(8, 64, d_x=2, driven=True, seed=3)
    x, u = torch.from_numpy(d.x).float(), torch.from_numpy(d.u).float()
    w = build_features(x, u, 32, fit_cfg)
    assert w.feats.shape[-1] == fit_cfg.d_in == TINY_R2.d_in + fit_cfg.max_dx
    poisoned = x.clone()
    poisoned[:, 32:] = 1e6
    assert torch.equal(build_features(poisoned, u, 32, fit_cfg).feats, w.feats)
    flipped = u.clone()
    flipped[:, 40:] *= -1
    moved = (build_features(x, flipped, 32, fit_cfg).feats - w.feats)[..., -fit_cfg.max_dx :].abs()
    assert moved[:, 41:].max() > 10 * moved[:, :32].max()
    fit = w.feats[:, :31, -fit_cfg.max_dx :][..., :2]
    one_step = ((fit - w.x_norm[:, 1:32, :2]) ** 2).mean()
    stay = ((w.x_norm[:, :31, :2] - w.x_norm[:, 1:32, :2]) ** 2).mean()
    assert one_step < 0.05 * stay
    old = DynTransformer(TINY_R2).eval()
    grown = DynTransformer(fit_cfg).eval()
    grown.load_grown(old.state_dict(), TINY_R2)
    xc, uc, uf = _windows()
    assert torch.allclose(forecast(grown, xc, uc, uf), forecast(old, xc, uc, uf), atol=1e-5)


def test_fit_gate_makes_the_fit_the_next_state_base_where_a_state_is_observed() -> None:
    """With a zero head, a new network with `fit_gate` predicts the next state by the in-context fit
    at observed positions and stays put elsewhere; the second patch element and the horizon keep
    the last observed state; grown onto weights without it, nothing changes."""
    torch.manual_seed(0)
    fit_cfg = TransformerConfig(**{**TINY_R2.to_dict(), "context_fit": True})
    gate_cfg = TransformerConfig(**{**fit_cfg.to_dict(), "fit_gate": True})
    d = damped_oscillators(4, 48, d_x=2, driven=True, seed=5)
    x, u = torch.from_numpy(d.x).float(), torch.from_numpy(d.u).float()
    mask = torch.zeros(4, 48, dtype=torch.bool)
    mask[:, 10] = True
    win = build_features(x, u, 24, gate_cfg, state_mask=mask)
    model = DynTransformer(gate_cfg).eval()
    with torch.no_grad():
        for p in model.head.parameters():
            p.zero_()
        out = model(win.feats)
    fit = win.feats[..., -gate_cfg.max_dx :]
    seen = [t for t in range(24) if t != 10]
    assert torch.allclose(out[:, seen, 0], fit[:, seen], atol=1e-5)
    assert torch.allclose(out[:, 10, 0], win.feats[:, 9, : gate_cfg.max_dx], atol=1e-6)  # masked: stay put
    assert torch.allclose(out[:, 30, 0], win.feats[:, 23, : gate_cfg.max_dx], atol=1e-6)  # horizon
    assert torch.allclose(out[:, 5, 1], win.feats[:, 5, : gate_cfg.max_dx], atol=1e-6)  # two steps ahead
    old = DynTransformer(fit_cfg).eval()
    grown = DynTransformer(gate_cfg).eval()
    grown.load_grown(old.state_dict(), fit_cfg)
    assert torch.count_nonzero(grown.fit_gate) == 0
    xc, uc, uf = _windows()
    assert torch.allclose(forecast(grown, xc, uc, uf), forecast(old, xc, uc, uf), atol=1e-5)
    with pytest.raises(ValueError, match="fit_gate needs residual and context_fit"):
        TransformerConfig(**{**TINY.to_dict(), "fit_gate": True})


def test_fit_clamp_bounds_the_fit_rollout_and_grows_onto_the_default() -> None:
    """`fit_clamp` clips the fit's rollout to ±clamp context stds: an unstable context (a growing
    exponential) drives the default fit to its ±20 bound, a clamp of 3 to ±3; where the fit stays
    inside the bound, both agree. An old config loads with the default; a bad clamp is named."""
    t = torch.arange(64, dtype=torch.float32)
    x = torch.stack([torch.exp(0.08 * t), 0.08 * torch.exp(0.08 * t)], -1)[None]
    u = torch.zeros(1, 64, 1)
    fit_cfg = TransformerConfig(**{**TINY_R2.to_dict(), "context_fit": True})
    tight = TransformerConfig(**{**fit_cfg.to_dict(), "fit_clamp": 3.0})
    wide = build_features(x, u, 32, fit_cfg).feats[0, :, -fit_cfg.max_dx :]
    bounded = build_features(x, u, 32, tight).feats[0, :, -tight.max_dx :]
    assert wide.abs().max() == pytest.approx(20.0) and bounded.abs().max() == pytest.approx(3.0)
    inside = wide.abs().max(-1).values < 3.0
    assert inside[:20].all() and torch.allclose(wide[inside], bounded[inside])
    old = {k: v for k, v in fit_cfg.to_dict().items() if k != "fit_clamp"}
    assert TransformerConfig.from_dict(old).fit_clamp == 20.0
    grown = DynTransformer(tight).eval()
    grown.load_grown(DynTransformer(fit_cfg).state_dict(), fit_cfg)  # same weights, a tighter bound
    for bad in (0.0, -1.0, True, "3"):
        with pytest.raises(ValueError, match="fit_clamp must be a number > 0"):
            TransformerConfig(**{**fit_cfg.to_dict(), "fit_clamp": bad})


# ----------------------------------------------------------------------------- the loop


def test_warmup_is_a_fraction_of_the_planned_steps() -> None:
    cfg = TrainConfig(steps=400, lr=1e-3, warmup_steps=100, warmup_frac=0.05)
    assert warmup_of(cfg, 400) == 20
    assert lr_at(19, cfg, 400) == pytest.approx(1e-3)
    assert lr_at(399, cfg, 400) < 2e-4
    assert warmup_of(TrainConfig(steps=400, warmup_steps=100), 400) == 100


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"max_seconds": 0}, "max_seconds"), ({"epochs": 0.0}, "epochs"), ({"loss_units": "pool"}, "loss_units"),
     ({"val_metric": "nmse"}, "val_metric"), ({"warmup_frac": 1.5}, "warmup_frac")],
)
def test_a_budget_without_a_step_or_an_unknown_option_is_an_error_naming_it(kw: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"TrainConfig.{field}"):
        TrainConfig(**kw)


def test_horizon_loss_counts_only_targets_at_or_after_the_context() -> None:
    out = torch.zeros(2, 10, 2, 3)
    tgt = torch.ones(2, 10, 3)
    valid = torch.ones(2, 3)
    _, n_all = patch_loss(out, tgt, valid)
    _, n_h = patch_loss(out, tgt, valid, first_target=torch.tensor([6, 8]))
    # patch 0: targets 1..9 -> rows count 4 and 2; patch 1: targets 2..9 -> 4 and 2; times 3 dims
    assert int(n_all) == 2 * 3 * (9 + 8)
    assert int(n_h) == 3 * (4 + 2 + 4 + 2)
    sse, _ = patch_loss(out, tgt, valid, scale=torch.full((2, 3), 2.0))
    assert float(sse) == pytest.approx(4.0 * float(n_all))


def test_data_units_loss_scales_with_the_data_and_context_units_do_not(data) -> None:
    tr, _ = data
    torch.manual_seed(0)
    model = DynTransformer(TINY)  # no level/scale inputs: the network's output is scale-free
    cfg_c = TrainConfig(
        batch_size=8, seq_len=32, ctx_min=16, ctx_max=16, precision="fp32", mask_rate=0.0, huber_delta=None
    )
    cfg_d = TrainConfig(**{**cfg_c.to_dict(), "loss_units": "data"})
    batch = sample_batch(TrainingData(tr, 8, 2, "t"), 0, cfg_c)
    big = {**batch, "x": batch["x"] * 10.0}
    with torch.no_grad():
        lc, lc10 = (float(training_loss(model, b, cfg_c, False)) for b in (batch, big))
        ld, ld10 = (float(training_loss(model, b, cfg_d, False)) for b in (batch, big))
    assert lc10 == pytest.approx(lc, rel=1e-4)
    assert ld10 == pytest.approx(100.0 * ld, rel=1e-3)


def test_a_guard_stop_validates_first_and_says_so(tmp_path: Path, data) -> None:
    tr, va = data
    torch.manual_seed(0)
    model = DynTransformer(TINY_R2)
    cfg = TrainConfig(
        steps=10_000, batch_size=8, seq_len=32, ctx_min=16, ctx_max=16, val_every=10_000, ckpt_every=10**9,
        max_seconds=0.5, precision="fp32", val_metric="mse", loss_units="data", huber_delta=None, warmup_frac=0.01,
    )
    res = train(model, tr, va, cfg, log=None)
    assert res.stopped_by == "max_seconds"
    assert 0 < res.steps < res.steps_planned == 10_000
    assert res.best_step == res.steps  # the final validation ran at the stop, not only at val_every
    assert res.warmup_steps == 100 and res.peak_lr <= cfg.lr


def test_step_budget_runs_every_planned_step_whatever_the_pool_size(data) -> None:
    tr, va = data
    small = tr.subset(np.arange(3))
    model = SmallTransformer(
        model_overrides={"d_model": 16, "n_layers": 1, "n_heads": 2, "d_ff": 32, "residual": True},
        steps=7, epochs=None, batch_size=8, warmup_frac=0.2, patience=None, val_every=3, precision="fp32",
        standardize=True, val_metric="mse", loss_units="data",
    )
    model.fit(small, va, seed=0)
    info = model.fit_info()
    assert info is not None
    assert info["steps"] == info["steps_planned"] == 7 and info["stopped_by"] == "schedule"
    assert info["warmup_steps"] == 2 and info["peak_lr"] == pytest.approx(SmallTransformer.train_defaults["lr"])


def test_standardized_predictor_scores_in_the_dataset_units(data) -> None:
    """val_metric=mse with the pool std: the trainer's best validation equals the benchmark's MSE."""
    tr, va = data
    scaled_tr = type(tr).from_arrays(tr.x * 50.0, tr.u, 0.1)
    scaled_va = type(va).from_arrays(va.x * 50.0, va.u, 0.1)
    model = SmallTransformer(
        model_overrides={"d_model": 16, "n_layers": 1, "n_heads": 2, "d_ff": 32, "residual": True},
        steps=4, epochs=None, batch_size=8, warmup_frac=0.25, patience=None, val_every=4, precision="fp32",
        standardize=True, val_metric="mse", loss_units="data", seq_len=64, ctx_min=32, ctx_max=32, val_context=32,
    )
    model.fit(scaled_tr, scaled_va, seed=0)
    xc, uc, uf, xf = scaled_va.windows(32, 32)
    starts0 = slice(0, len(scaled_va))  # windows() starts at step 0 first: one window per row
    pred = model.predict(xc[starts0], uc[starts0], uf[starts0])
    mse = float(((pred - xf[starts0]) ** 2).sum(-1).mean())
    assert model.fit_info()["best_val"] == pytest.approx(mse, rel=1e-3)


def test_fine_tuning_from_a_first_recipe_checkpoint_records_the_fit(tmp_path: Path, data) -> None:
    tr, va = data
    torch.manual_seed(0)
    net = DynTransformer(TINY)
    ckpt.save_model(tmp_path, net.state_dict(), TINY.to_dict())
    ft = FMFinetuned(str(tmp_path), steps=5, epochs=None, batch_size=8, warmup_frac=0.2, patience=None,
                     val_every=5, precision="fp32", standardize=True, val_metric="mse", loss_units="data")
    ft.fit(tr, va, seed=1)
    assert ft.fit_info()["steps"] == 5
    # `batch_size` is the training batch (a protocol budget's name for it), never the predict chunk
    t = min(int(ft.train_kwargs.get("seq_len", 64)), tr.x.shape[1])
    assert ft.fit_info()["tokens"] == 5 * 8 * t and ft.predict_batch_size == 256
    json.dumps(ft.fit_info())  # the record field is JSON


# ----------------------------------------------------------------------------- the paper's baselines


def test_fnn_step_budget_and_the_papers_next_state_target(data) -> None:
    tr, va = data
    a = FNN(window=8, hidden=(16,), max_epochs=50, steps_per_epoch=4, max_steps=10, patience=100)
    a.fit(tr, va, seed=0)
    assert a.fit_info()["steps"] == 10 and a.fit_info()["stopped_by"] == "schedule"
    b = FNNPaper(window=8, hidden=(16,), max_epochs=3, steps_per_epoch=4)
    b.fit(tr, va, seed=0)
    xc, uc, uf, _ = va.windows(16, 8)
    pa, pb = a.predict(xc, uc, uf), b.predict(xc, uc, uf)
    assert pa.shape == pb.shape and not np.allclose(pa, pb)
    with pytest.raises(ValueError, match="max_steps"):
        FNN(max_steps=0)
    with pytest.raises(ValueError, match="next state by definition"):
        FNNPaper(target="increment")


def test_lr_paper_is_plain_least_squares(data) -> None:
    tr, va = data
    m = LinearRegressionPaper(window=8)
    m.fit(tr, va, seed=0)
    assert m.ridge_selected == 0.0 and m.name == "lr-paper"


def test_autoregressive_decoding_feeds_its_predictions_back() -> None:
    torch.manual_seed(0)
    model = DynTransformer(TINY_R2).eval()
    x, _, _ = _windows(c=16, m=8)
    u, uf = torch.zeros(x.shape[0], 16, 1), torch.zeros(x.shape[0], 8, 1)
    direct = forecast(model, x, u, uf)
    ar = forecast_autoregressive(model, x, u, uf)
    assert ar.shape == direct.shape
    # step 0 reads the same position with the same context: both decodes agree there (u = 0)
    assert torch.allclose(ar[:, 0], direct[:, 0], atol=1e-4)
    assert not torch.allclose(ar[:, 1:], direct[:, 1:], atol=1e-3)
    with torch.no_grad():
        for p in model.head.parameters():
            p.zero_()
    assert torch.allclose(forecast_autoregressive(model, x, u, uf), x[:, -1:].expand_as(ar), atol=1e-5)
    with pytest.raises(ValueError, match="decode must be one of"):
        SmallTransformer(decode="beam")
