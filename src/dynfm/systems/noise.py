"""Coloured noise for action signals.

Pink noise has power spectral density S(f) ∝ 1/f. It is made by shaping white Gaussian noise in
the frequency domain (amplitude ∝ f^(-1/2), the DC bin set to zero) and normalizing each
sequence to unit standard deviation, so the amplitude is set by the caller alone.
"""

from __future__ import annotations

import numpy as np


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
