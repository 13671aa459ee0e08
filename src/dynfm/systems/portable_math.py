"""Floating-point arithmetic whose bits do not depend on the CPU, the BLAS kernel or numpy's SIMD dispatch.

Why this module exists: a published dataset version never changes its bytes, so the generators must
compute the same bits on every machine. numpy's elementwise ``+ − × ÷``, ``sqrt``, comparisons,
``rint``, ``ldexp`` and casts are correctly rounded IEEE-754 operations: the SIMD width (SSE, AVX2,
AVX-512) cannot change their results. What can change them:

* **BLAS** (``np.matmul``, ``np.dot``, ``@`` on float arrays) sums a dot product in an order, and
  with or without fused multiply-adds, chosen by the kernel OpenBLAS picks for the CPU. For a
  5-long float32 dot (``sgemv_t``), the Haswell/Zen kernel gives ``((p0+p1)+(p2+p3))+p4``, the
  Skylake-X kernel an FMA chain, and the Prescott kernel ``(((p0+p1)+p2)+p3)+p4`` — three results;
* **numpy's dispatched transcendental loops**: float32 ``np.exp`` has AVX2+FMA3 and AVX-512 loops
  that differ from its baseline loop (and float64 ``np.exp`` has an AVX-512 loop of its own);
* **reductions whose order is an implementation detail** (pairwise sums, einsum's inner loops):
  fixed for one numpy build, free to change with a numpy release.

So the portable generators use only the correctly rounded operations, with every reduction
written as an explicit loop in index order, and these helpers for what numpy's own would leave to
the CPU. They assume IEEE-754 default floating-point mode (round to nearest, subnormals kept):
numpy never changes it, and `check_fp_environment` refuses a process where something else did.

* `fma_f32` — an exactly rounded float32 fused multiply-add from float64 operations; with it,
  `dot_sgemv_skylakex` reproduces OpenBLAS's Skylake-X small-``m`` ``sgemv_t`` order (the machine
  that made ``rkhs-control@v1``) on any CPU;
* `exp_f64` — ``exp`` in float64 by Cody–Waite range reduction and a degree-13 Taylor polynomial
  (about 1 ulp), built from ``× + rint ldexp`` alone;
* `cos_sin_2pi` — ``cos``/``sin`` of ``2π·f``, the twiddle table of a portable inverse DFT.
"""

from __future__ import annotations

import numpy as np

# fdlibm's split of ln 2: LN2_HI has 21 trailing zero bits, so k·LN2_HI is exact for |k| < 2**21
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
# exp(x) below this is under float64's normal range (2**-1022): it is returned as 0
EXP_F64_MIN_ARG = -708.0
_EXP_F64_MAX_ARG = 709.0
_EXP_TERMS = 13  # |r| <= ln2/2 after the reduction: r**14/14! < 5e-18, under one ulp of 1
_TRIG_TERMS = 12  # |θ| <= π/4: θ**25/25! < 1e-27


def check_fp_environment() -> None:
    """Refuse a process whose floating-point mode flushes subnormals (FTZ/DAZ).

    numpy leaves the x86 MXCSR at the IEEE default; a library that sets flush-to-zero or
    denormals-are-zero process-wide would change the last bits of tiny values, so a portable build
    stops rather than write bytes nobody else can rebuild."""
    tiny = np.array([np.finfo(np.float32).smallest_subnormal], dtype=np.float32)
    if not (tiny * np.float32(1.0))[0] > 0 or not (tiny + tiny)[0] > tiny[0]:
        raise RuntimeError(
            "dynfm.systems.portable_math: this process flushes subnormal floats to zero (FTZ/DAZ set by a "
            "library); a portable build needs the IEEE-754 default mode, so it would not reproduce elsewhere"
        )


def fma_f32(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``round_f32(a·b + c)`` with one rounding, for float32 ``a``, ``b``, ``c`` (broadcast).

    ``a·b`` is exact in float64 (24 + 24 significant bits). The float64 sum ``s`` may round; a
    second rounding to float32 is then wrong only where ``s`` lands exactly on a float32 midpoint
    while the exact sum does not (double rounding). There, and only there, ``s`` is moved one
    float64 ulp towards the exact sum (its error ``e`` by TwoSum), which breaks the tie the way the
    exact value does: rounding to odd, which float64's 29 extra bits make exact everywhere else. A
    result in float32's subnormal range takes the same round-to-odd step wherever ``s`` is inexact.
    """
    p = np.multiply(np.asarray(a, np.float64), np.asarray(b, np.float64))
    c64 = np.asarray(c, np.float64)
    s = p + c64
    bits = s.view(np.int64)
    # a float32 midpoint in float64: the 29 bits under float32's precision are 1 followed by zeros
    # (normal range; a subnormal float32 target has fewer bits, so it takes the repair path too)
    suspect = (bits & 0x1FFFFFFF) == 0x10000000
    suspect |= np.abs(s) < np.float64(np.finfo(np.float32).tiny)
    if suspect.any():
        bb = s - p
        e = (p - (s - bb)) + (c64 - bb)  # TwoSum: s + e == p + c exactly
        fix = suspect & (e != 0) & ((bits & 1) == 0)  # round to odd: an even last bit moves towards e
        if fix.any():
            step = np.where((e > 0) == (s > 0), 1, -1).astype(np.int64)
            s = np.where(fix, (bits + step).view(np.float64), s)
    return s.astype(np.float32)


def dot_sgemv_skylakex(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``a [B, m, k] · x [B, k] → [B, m]`` in float32, summed as OpenBLAS's Skylake-X ``sgemv_t`` does.

    ``np.matmul`` on float32 ``[m, k] @ [k]`` calls ``sgemv_t`` with a ``k``-long dot per output.
    On a Skylake-X (AVX-512) CPU, OpenBLAS takes its small-``m`` kernels
    (``sgemv_t_microk_skylakex_template.c``): for ``k = 4``, ``(p0+p1)+(p2+p3)`` — the order of the
    Haswell and Sandy Bridge kernels too; for ``k = 5``, 16 outputs at a time, the FMA chain
    ``fma(a4,x4, fma(a3,x3, fma(a2,x2, fma(a1,x1, a0·x0))))``. Those are the two shapes the RKHS
    corpora use (``rkhs-pretrain``: k = 4; ``rkhs-control``: k = 5 with m = 16 support points); other
    ``k`` are refused rather than guessed. Each product is a correctly rounded float32 ``×``.
    """
    k = a.shape[-1]
    p = [a[..., j] * x[:, None, j] for j in range(k)]
    if k == 4:
        return (p[0] + p[1]) + (p[2] + p[3])
    if k == 5:
        if a.shape[1] % 16:
            raise ValueError(f"dot_sgemv_skylakex: k = 5 is emulated for m a multiple of 16, got m = {a.shape[1]}")
        acc = p[0]
        for j in range(1, 5):
            acc = fma_f32(a[..., j], x[:, None, j], acc)
        return acc
    raise ValueError(f"dot_sgemv_skylakex: only k = 4 or 5 is emulated, got k = {k}")


def exp_f64(x: np.ndarray) -> np.ndarray:
    """``exp(x)`` in float64 from correctly rounded operations only: the same bits on every CPU.

    ``x = k·ln2 + r`` with ``k = rint(x/ln2)`` and ``r`` by Cody–Waite (two-part ln 2, so ``r`` is
    accurate to a few ulps of itself); ``exp(r)`` by Horner's rule on the degree-13 Taylor
    polynomial (``|r| <= ln2/2``); the result is ``ldexp(exp(r), k)``, exact. Arguments below
    `EXP_F64_MIN_ARG` give 0 (the value would be under float64's normal range, and is 0 in
    float32 anyway), above 709 ``inf``; NaN stays NaN.
    """
    x = np.asarray(x, dtype=np.float64)
    xc = np.where(np.isnan(x), 0.0, np.clip(x, EXP_F64_MIN_ARG, _EXP_F64_MAX_ARG))  # NaN: set below
    k = np.rint(xc * _INV_LN2)
    r = (xc - k * _LN2_HI) - k * _LN2_LO
    p = np.full_like(r, 1.0)
    for n in range(_EXP_TERMS, 0, -1):  # 1 + r/1·(1 + r/2·(1 + … (1 + r/13)))
        p *= r
        p *= 1.0 / n if n > 1 else 1.0
        p += 1.0
    out = np.ldexp(p, k.astype(np.int32))
    out[x < EXP_F64_MIN_ARG] = 0.0
    out[x > _EXP_F64_MAX_ARG] = np.inf
    out[np.isnan(x)] = np.nan
    return out


def cos_sin_2pi(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``cos(2πf)``, ``sin(2πf)`` in float64 for any ``f``, from correctly rounded operations only.

    ``f`` is reduced to ``g = f − q/4`` with ``q = rint(4f)``, so ``|2πg| <= π/4``; there the Taylor
    series (12 terms) give cos and sin to about an ulp, and the quadrant ``q mod 4`` swaps and
    negates them exactly. Quarter turns come out exact (0, ±1). Used for twiddle tables, so speed
    does not matter.
    """
    f = np.asarray(f, dtype=np.float64)
    q = np.rint(4.0 * f)
    t = (f - q * 0.25) * (2.0 * np.pi)
    t2 = t * t
    c = np.zeros_like(t)
    s = np.zeros_like(t)
    for n in range(_TRIG_TERMS, 0, -1):  # cos: Σ (−t²)^n/(2n)!, sin: t·Σ (−t²)^n/(2n+1)!
        c = 1.0 - t2 * c / ((2 * n - 1) * (2 * n))
        s = 1.0 - t2 * s / ((2 * n) * (2 * n + 1))
    s = t * s
    quad = (q.astype(np.int64) % 4 + 4) % 4
    cos = np.select([quad == 0, quad == 1, quad == 2], [c, -s, -c], s)
    sin = np.select([quad == 0, quad == 1, quad == 2], [s, c, -s], -c)
    return cos + 0.0, sin + 0.0  # no negative zeros: −0.0 and 0.0 are the same table entry


def numpy_dispatch_targets() -> list[str]:
    """The SIMD targets numpy dispatches to in this process (found on the CPU, not disabled by
    ``NPY_DISABLE_CPU_FEATURES``): e.g. ``["X86_V3"]`` on an AVX2 CPU, ``["X86_V3", "X86_V4",
    "AVX512_ICL"]`` on an Ice Lake. What numpy's float32 ``exp`` (and so a ``numpy``-arithmetic
    build) computes depends on it; a ``portable`` build does not."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__  # numpy >= 2: no public API

    return [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
