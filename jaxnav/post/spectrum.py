"""Power spectral density of IMU records: the report's raw periodogram and Welch's average.

Densities are one-sided, in the signal's unit² per Hz (scipy.signal's convention): white noise
of Allan coefficient N (unit/√Hz, IEEE Std 952's two-sided density N²) shows as a flat 2N².
:func:`white_density` reads N back from a band of the spectrum.
"""

from __future__ import annotations

import numpy as np

from .allan import check_record


def psd(y, rate: float, method: str = "welch", nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of a record y (N,) or (N, k) sampled at ``rate`` [Hz]: ``"periodogram"``
    (the report's: one unsmoothed transform of the whole record, mean removed) or ``"welch"``
    (Hann windows of ``nperseg`` samples, default N/16, half overlapping: far less scatter,
    coarser in frequency). Returns f [Hz] (F,) and P (F,) or (F, k) [unit²/Hz]."""
    from scipy import signal  # imported when used: it adds a fraction of a second to every `import jaxnav`

    y = check_record(y, rate)
    if method == "periodogram":
        f, p = signal.periodogram(y, fs=rate, detrend="constant", axis=0)
    elif method == "welch":
        seg = max(8, y.shape[0] // 16) if nperseg is None else int(nperseg)
        if not 8 <= seg <= y.shape[0]:
            raise ValueError(f"nperseg must lie between 8 and the record's {y.shape[0]} samples, got {nperseg}")
        f, p = signal.welch(y, fs=rate, nperseg=seg, axis=0)
    else:
        raise ValueError(f"method must be 'welch' or 'periodogram', got {method!r}")
    return f[1:], p[1:]  # the DC bin holds the bias, not noise


def white_density(f: np.ndarray, p: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    """The white-noise coefficient N [unit/√Hz] from a one-sided PSD: sqrt(mean(P)/2) over the
    band (f_lo, f_hi) [Hz], leaving out values above 10x the band's median (resonance lines;
    a raw periodogram's own χ²₂ scatter passes that 99.9 % of the time, so the mean stays
    unbiased to 0.3 %, where a median would read it 17 % low)."""
    sel = (f >= band[0]) & (f <= band[1])
    if sel.sum() < 3:
        raise ValueError(f"band {band} Hz holds {int(sel.sum())} frequencies; widen it")
    q = p[sel]
    keep = q <= 10 * np.median(q, axis=0)
    return np.sqrt((q * keep).sum(axis=0) / keep.sum(axis=0) / 2)
