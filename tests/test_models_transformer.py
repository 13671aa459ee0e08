"""The foundation transformer: sizes, causality, no horizon leak, masking, patch 2, overfitting, bad input."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dynfm.models.foundation import FMPretrained
from dynfm.models.transformer_predictor import TransformerPredictor
from dynfm.networks.transformer import (
    PRESETS,
    DynTransformer,
    TransformerConfig,
    build_features,
    forecast,
    horizon_from_output,
    preset,
)
from dynfm.training.config import TrainConfig
from dynfm.training.step import TrainingData, patch_loss, sample_batch
from dynfm.training.synthetic import damped_oscillators

TINY = TransformerConfig(d_model=16, n_layers=2, n_heads=2, d_ff=32)


def tiny_model(seed: int = 0) -> DynTransformer:
    torch.manual_seed(seed)
    return DynTransformer(TINY).eval()


@pytest.mark.parametrize(("name", "target", "layers"), [("fm-3.4m", 3.4e6, 20), ("st-200k", 200e3, 8)])
def test_parameter_counts_within_ten_percent(name: str, target: float, layers: int) -> None:
    model = DynTransformer(PRESETS[name])
    assert model.cfg.n_layers == layers
    n = sum(p.numel() for p in model.parameters())
    assert n == model.n_params
    assert abs(n - target) / target <= 0.10, f"{name}: {n} parameters"


def test_causality_outputs_up_to_t_ignore_later_inputs() -> None:
    model = tiny_model()
    feats = torch.randn(3, 40, TINY.d_in)
    t = 17
    changed = feats.clone()
    changed[:, t + 1 :] = torch.randn(3, 40 - t - 1, TINY.d_in) * 5
    with torch.no_grad():
        a, b = model(feats), model(changed)
    assert torch.allclose(a[:, : t + 1], b[:, : t + 1], atol=1e-6)
    assert not torch.allclose(a[:, t + 1 :], b[:, t + 1 :], atol=1e-3)  # the test can fail


def test_prediction_never_depends_on_horizon_states() -> None:
    model = tiny_model()
    x = torch.randn(4, 64, 3)
    u = torch.randn(4, 64, 1)
    c = 32
    other = x.clone()
    other[:, c:] = torch.randn(4, 32, 3) * 100
    other[0, c + 3, 1] = float("nan")  # even NaN placeholders cannot reach the network
    wa, wb = build_features(x, u, c, TINY), build_features(other, u, c, TINY)
    assert torch.equal(wa.feats, wb.feats)
    assert torch.equal(wa.mean, wb.mean) and torch.equal(wa.std, wb.std)
    with torch.no_grad():
        assert torch.equal(model(wa.feats), model(wb.feats))
    # ...while the context does matter
    ctx_changed = x.clone()
    ctx_changed[:, c - 1] += 1.0
    assert not torch.equal(build_features(ctx_changed, u, c, TINY).feats, wa.feats)


def test_forecast_reads_one_forward_pass_and_denormalizes() -> None:
    model = tiny_model()
    x_ctx, u_ctx, u_fut = torch.randn(2, 10, 2), torch.randn(2, 10, 1), torch.randn(2, 5, 1)
    pred = forecast(model, x_ctx, u_ctx, u_fut)
    assert pred.shape == (2, 5, 2)
    x = torch.cat([x_ctx, torch.zeros(2, 5, 2)], 1)
    win = build_features(x, torch.cat([u_ctx, u_fut], 1), 10, TINY)
    with torch.no_grad():
        out = model(win.feats)
    manual = horizon_from_output(out, 10, 5) * win.std[:, None] + win.mean[:, None]
    assert torch.allclose(pred, manual[..., :2])
    # shifting the context shifts the forecast (normalization from the context)
    shifted = forecast(model, x_ctx + 10.0, u_ctx, u_fut)
    assert torch.allclose(shifted, pred + 10.0, atol=1e-4)


def test_output_patch_two_aligned_with_next_two_states() -> None:
    model = tiny_model()
    out = model(torch.randn(2, 12, TINY.d_in))
    assert out.shape == (2, 12, 2, TINY.max_dx)
    target = torch.randn(2, 12, TINY.max_dx)
    valid = torch.ones(2, TINY.max_dx)
    perfect = torch.zeros(2, 12, 2, TINY.max_dx)
    perfect[:, :11, 0] = target[:, 1:]  # position t -> x[t+1]
    perfect[:, :10, 1] = target[:, 2:]  # position t -> x[t+2]
    sse, count = patch_loss(perfect, target, valid)
    assert float(sse) == 0.0 and float(count) == 2 * TINY.max_dx * (11 + 10)
    swapped = perfect.flip(2)
    assert float(patch_loss(swapped, target, valid)[0]) > 0


def test_masking_rate_and_mask_reaches_the_input() -> None:
    data = TrainingData(damped_oscillators(32, 64, d_x=2, seed=0), 8, 2, "t")
    cfg = TrainConfig(batch_size=256, mask_rate=0.1, seed=3)
    masks = torch.cat([sample_batch(data, s, cfg)["mask"] for s in range(8)])
    rate = masks.float().mean().item()
    assert abs(rate - 0.1) < 0.01, rate
    b = sample_batch(data, 0, cfg)
    win = build_features(b["x"], b["u"], b["ctx"], TINY, d_x=b["d_x"], state_mask=b["mask"])
    obs = win.feats[..., TINY.max_dx]
    in_ctx = torch.arange(64)[None] < b["ctx"][:, None]
    assert torch.equal(obs.bool(), in_ctx & ~b["mask"])
    assert torch.all(win.feats[..., : TINY.max_dx][~(in_ctx & ~b["mask"])] == 0)
    none = TrainConfig(batch_size=64, mask_rate=0.0)
    assert not sample_batch(data, 0, none)["mask"].any()


def test_small_model_overfits_a_tiny_batch() -> None:
    torch.manual_seed(0)
    model = DynTransformer(TransformerConfig(d_model=32, n_layers=2, n_heads=2, d_ff=64))
    ts = damped_oscillators(4, 32, d_x=2, seed=1)
    x, u = torch.from_numpy(ts.x), torch.from_numpy(ts.u)
    win = build_features(x, u, 16, model.cfg)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(150):
        sse, count = patch_loss(model(win.feats), win.x_norm, win.dim_valid)
        loss = sse / count
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.05 * losses[0], (losses[0], losses[-1])


def test_one_model_serves_any_system_size() -> None:
    pred = TransformerPredictor(tiny_model())
    for dx, du in [(1, 1), (4, 2), (8, 1)]:
        out = pred.predict(np.random.randn(2, 16, dx), np.random.randn(2, 16, du), np.random.randn(2, 8, du))
        assert out.shape == (2, 8, dx) and out.dtype == np.float32


@pytest.mark.parametrize(
    ("x", "u", "uf", "match"),
    [
        (np.zeros((2, 16)), np.zeros((2, 16, 1)), np.zeros((2, 8, 1)), "3-d array"),
        (np.zeros((2, 16, 2), np.int64), np.zeros((2, 16, 1)), np.zeros((2, 8, 1)), "float array"),
        (np.full((2, 16, 2), np.nan), np.zeros((2, 16, 1)), np.zeros((2, 8, 1)), "NaN or inf"),
        (np.zeros((2, 16, 2)), np.zeros((2, 16, 1)), np.full((2, 8, 1), np.inf), "NaN or inf"),
        (np.zeros((2, 16, 9)), np.zeros((2, 16, 1)), np.zeros((2, 8, 1)), "maximum d_x = 8"),
        (np.zeros((2, 16, 2)), np.zeros((2, 16, 3)), np.zeros((2, 8, 3)), "maximum d_u = 2"),
        (np.zeros((2, 16, 2)), np.zeros((3, 16, 1)), np.zeros((2, 8, 1)), "u_ctx must be"),
        (np.zeros((2, 16, 2)), np.zeros((2, 16, 1)), np.zeros((2, 8, 2)), "u_future must be"),
        (np.zeros((2, 16, 2)), np.zeros((2, 16, 1)), np.zeros((2, 0, 1)), "horizon"),
    ],
)
def test_bad_predict_input_says_what_was_expected(x, u, uf, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        TransformerPredictor(tiny_model()).predict(x, u, uf)


def test_fm_pre_missing_checkpoint_is_a_clear_error(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="never runs with random weights"):
        FMPretrained(checkpoint=str(tmp_path / "nowhere"))


def test_config_rejects_nonsense_and_unknown_keys() -> None:
    with pytest.raises(ValueError, match="divisible"):
        TransformerConfig(d_model=30, n_heads=4)
    with pytest.raises(ValueError, match="positive int"):
        TransformerConfig(n_layers=0)
    with pytest.raises(ValueError, match="unknown keys"):
        TransformerConfig.from_dict({**TINY.to_dict(), "bogus": 1})
    with pytest.raises(KeyError, match="unknown transformer preset"):
        preset("gpt-5")
