"""Coloured noise for action signals.

Pink noise has power spectral density S(f) ∝ 1/f. It is made by shaping white Gaussian noise in
the frequency domain (amplitude ∝ f^(-1/2), the DC bin set to zero) and normalizing each
sequence to unit standard deviation, so the amplitude is set by the caller alone.

`pink_noise` (``np.fft.irfft``, numpy's pairwise mean and std) made the v1 corpora;
`pink_noise_portable` draws the same random numbers and computes the same signal with correctly
rounded operations only — the inverse DFT as an explicit sum over frequencies with a twiddle table
from `portable_math.cos_sin_2pi`, the mean and std as sums in time order — so its bits depend on
neither the FFT library's algorithm nor the CPU (docs/design.md "Reproducible across CPUs").
"""

from __future__ import annotations

import numpy as np

from dynfm.systems.portable_math import cos_sin_2pi


def colored_noise(rng: np.random.Generator, n: int, length: int, exponent: float = 1.0) -> np.ndarray:
    """``[n, length]`` noise with PSD ∝ 1/f^exponent (1 = pink, 0 = white), unit std per row."""
    if length < 2:
        raise ValueError(f"colored_noise: length must be >= 2, got {length}")
    freqs = np.fft.rfftfreq(length)
    scale = np.zeros_like(freqs)
    scale[1:] = freqs[1:] ** (-exponent / 2.0)
    spectrum = (rng.standard_normal((n, freqs.size)) + 1j * rng.standard_normal((n, freqs.size))) * scale
    if length % 2 == 0:  # the Nyquist bin of a real signal is real
        spectrum[:, -1] = spectrum[:, -1].real * np.sqrt(2.0)
    sig = np.fft.irfft(spectrum, n=length, axis=1)
    sig -= sig.mean(axis=1, keepdims=True)
    std = sig.std(axis=1, keepdims=True)
    return sig / np.where(std > 0, std, 1.0)


def pink_noise(rng: np.random.Generator, n: int, length: int) -> np.ndarray:
    """``[n, length]`` pink (1/f) noise with zero mean and unit std per row."""
    return colored_noise(rng, n, length, exponent=1.0)


def pink_noise_portable(rng: np.random.Generator, n: int, length: int) -> np.ndarray:
    """`pink_noise` from the same draws of ``rng``, in CPU-independent arithmetic: ``[n, length]``.

    The spectrum is shaped by ``1/sqrt(f)`` (a correctly rounded ``sqrt`` and ``÷``, not ``pow``);
    ``irfft`` becomes ``x_t = Σ_k w_k (Re X_k cos(2πkt/L) − Im X_k sin(2πkt/L)) / L`` with ``w_k = 2``
    except at DC and Nyquist (whose imaginary parts ``irfft`` ignores too), summed over ``k`` in
    order; the mean and the (population) std are sums over ``t`` in order.
    """
    if length < 2:
        raise ValueError(f"pink_noise_portable: length must be >= 2, got {length}")
    nf = length // 2 + 1
    k = np.arange(nf, dtype=np.float64)
    scale = np.zeros(nf)
    scale[1:] = 1.0 / np.sqrt(k[1:] / length)  # f**(-1/2) with f = k/L
    re = rng.standard_normal((n, nf)) * scale
    im = rng.standard_normal((n, nf)) * scale
    weight = np.full(nf, 2.0)
    weight[0] = 1.0
    if length % 2 == 0:  # the Nyquist bin of a real signal is real
        re[:, -1] *= np.sqrt(2.0)
        weight[-1] = 1.0
    t = np.arange(length)
    cos, sin = cos_sin_2pi(((np.arange(nf)[:, None] * t[None, :]) % length) / length)  # [nf, L]
    cos *= (weight / length)[:, None]
    sin *= (weight / length)[:, None]
    sig = np.zeros((n, length))
    tmp = np.empty_like(sig)
    for j in range(1, nf):  # DC is zero (scale[0] = 0), and its term would add exactly 0
        np.multiply(re[:, j, None], cos[j], out=tmp)
        sig += tmp
        np.multiply(im[:, j, None], sin[j], out=tmp)
        sig -= tmp
    total = sig[:, 0].copy()
    for i in range(1, length):
        total += sig[:, i]
    sig -= (total / length)[:, None]
    ss = sig[:, 0] * sig[:, 0]
    for i in range(1, length):
        ss += sig[:, i] * sig[:, i]
    std = np.sqrt(ss / length)
    return sig / np.where(std > 0, std, 1.0)[:, None]
