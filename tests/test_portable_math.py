"""The CPU-independent arithmetic (dynfm.systems.portable_math) against exact rational arithmetic."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from dynfm.systems.noise import pink_noise, pink_noise_portable
from dynfm.systems.portable_math import (
    EXP_F64_MIN_ARG,
    check_fp_environment,
    cos_sin_2pi,
    dot_sgemv_skylakex,
    exp_f64,
    fma_f32,
)

F32 = np.float32


def exact_fma(a: np.float32, b: np.float32, c: np.float32) -> np.float32:
    """The float32 nearest to a·b + c (ties to even), by exact rational arithmetic."""
    v = Fraction(float(a)) * Fraction(float(b)) + Fraction(float(c))
    r = F32(float(v))
    near = [r, np.nextafter(r, F32(np.inf)), np.nextafter(r, F32(-np.inf))]
    return min(near, key=lambda q: (abs(Fraction(float(q)) - v), int(np.asarray(q).view(np.int32)) & 1))


def test_fma_f32_is_exactly_rounded_where_float64_would_round_twice() -> None:
    # a·b = 2**-24 − 2**-70: the float64 sum with c = 1 + 2**-23 lands on the float32 midpoint
    # 1 + 2**-23 + 2**-24, whose tie rounds up to even; the exact sum is below it
    a, b, c = np.array([2**-24 * (1 + 2**-23)], F32), np.array([1 - 2**-23], F32), np.array([1 + 2**-23], F32)
    naive = (a.astype(np.float64) * b + c.astype(np.float64)).astype(F32)
    assert naive[0] != F32(1 + 2**-23)  # the double rounding this guards against
    assert fma_f32(a, b, c)[0] == F32(1 + 2**-23) == exact_fma(a[0], b[0], c[0])


@pytest.mark.parametrize("scale", [0, -70], ids=["normal", "subnormal-results"])
def test_fma_f32_matches_exact_arithmetic(scale: int) -> None:
    rng = np.random.default_rng(11)
    n = 3000
    e = rng.integers(-20, 20, (3, n))
    a = (rng.standard_normal(n) * 2.0 ** (e[0] + scale)).astype(F32)
    b = (rng.standard_normal(n) * 2.0 ** (e[1] + scale)).astype(F32)
    c = (rng.standard_normal(n) * 2.0 ** (2 * e[2] + 2 * scale)).astype(F32)
    got = fma_f32(a, b, c)
    assert all(got[i] == exact_fma(a[i], b[i], c[i]) for i in range(n))


def test_dot_sgemv_skylakex_sums_in_the_kernels_order() -> None:
    rng = np.random.default_rng(2)
    a4, x4 = rng.uniform(-2, 2, (64, 16, 4)).astype(F32), rng.uniform(-2, 2, (64, 4)).astype(F32)
    p = [a4[..., j] * x4[:, None, j] for j in range(4)]
    assert np.array_equal(dot_sgemv_skylakex(a4, x4), (p[0] + p[1]) + (p[2] + p[3]))
    a5, x5 = rng.uniform(-2, 2, (64, 16, 5)).astype(F32), rng.uniform(-2, 2, (64, 5)).astype(F32)
    got = dot_sgemv_skylakex(a5, x5)
    for b, m in [(0, 0), (7, 3), (63, 15)]:  # fma(a4,x4, fma(a3,x3, fma(a2,x2, fma(a1,x1, a0·x0))))
        acc = a5[b, m, 0] * x5[b, 0]
        for j in range(1, 5):
            acc = exact_fma(a5[b, m, j], x5[b, j], acc)
        assert got[b, m] == acc
    with pytest.raises(ValueError, match="k = 4 or 5"):
        dot_sgemv_skylakex(a5[..., :3], x5[:, :3])


def test_exp_f64_is_within_an_ulp_and_handles_the_range_ends() -> None:
    x = np.concatenate([np.random.default_rng(0).uniform(-708, 5, 200_000), [0.0, -0.0, 1.0, -1.0]])
    got, ref = exp_f64(x), np.exp(x)
    assert np.max(np.abs(got - ref) / np.spacing(ref)) <= 1.0
    assert exp_f64(np.array([0.0]))[0] == 1.0
    ends = exp_f64(np.array([EXP_F64_MIN_ARG - 1e-9, -1e6, -np.inf, 710.0, np.inf, np.nan]))
    assert list(ends[:3]) == [0.0, 0.0, 0.0] and np.isinf(ends[3:5]).all() and np.isnan(ends[5])


def test_cos_sin_2pi_is_accurate_and_exact_at_quarter_turns() -> None:
    f = np.random.default_rng(1).uniform(-2, 2, 100_000)
    c, s = cos_sin_2pi(f)
    assert np.abs(c - np.cos(2 * np.pi * f)).max() < 1e-14 and np.abs(s - np.sin(2 * np.pi * f)).max() < 1e-14
    c, s = cos_sin_2pi(np.arange(8) / 4)
    assert list(c) == [1, 0, -1, 0] * 2 and list(s) == [0, 1, 0, -1] * 2


@pytest.mark.parametrize("length", [64, 63, 2])
def test_portable_pink_noise_is_numpys_signal_from_the_same_draws(length: int) -> None:
    a = pink_noise(np.random.default_rng(5), 200, length)
    b = pink_noise_portable(np.random.default_rng(5), 200, length)
    assert np.abs(a - b).max() < 1e-13  # the same signal up to rounding, from the same random numbers
    assert np.allclose(b.mean(axis=1), 0, atol=1e-12) and np.allclose(b.std(axis=1), 1, atol=1e-12)


def test_this_process_keeps_subnormals() -> None:
    check_fp_environment()  # raises where FTZ/DAZ flush subnormals, which a portable build refuses
