"""Position fixes from a ranging system: GPS/RTK, total station, camera (report eq 35).

A fix is the truth plus white noise with the system's σ (Table 2): RTK horizontal
10 mm + 1 ppm, vertical 20 mm + 1 ppm of the baseline to the base station; total station
2 mm + 2 ppm of the distance to the instrument, on every axis. No systematic errors. Fixes
come at a chosen interval; outages mark fixes unavailable, degraded intervals scale σ.
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import earth

Array = jax.Array


class Fixes(eqx.Module):
    """J position fixes: index (J,) of the IMU epoch each is taken at; t [s] (J,);
    lat, lon [rad], h [m] (J,); sigma_ned [m] (J, 3) their standard deviations; available
    (J,) bool, False inside outages (the value is still there, for scoring)."""

    index: Array
    t: Array
    lat: Array
    lon: Array
    h: Array
    sigma_ned: Array
    available: Array


def rtk_sigma(baseline: float = 0.0) -> tuple[float, float, float]:
    """RTK-DGPS σ (north, east, down) [m] at ``baseline`` [m] (Table 2)."""
    hor, ver = 0.010 + 1e-6 * baseline, 0.020 + 1e-6 * baseline
    return hor, hor, ver


def total_station_sigma(distance: float = 0.0) -> tuple[float, float, float]:
    """Total-station σ [m] on each axis at ``distance`` [m] from the instrument (Table 2)."""
    s = 0.002 + 2e-6 * distance
    return s, s, s


def _in(t: np.ndarray, spans: Sequence[tuple]) -> np.ndarray:
    m = np.zeros(t.shape, bool)
    for a, b, *_ in spans:
        m |= (t >= a) & (t < b)
    return m


def fix_epochs(truth, interval: float, start: float | None = None) -> np.ndarray:
    """Indices of the IMU epochs every ``interval`` [s] (a whole multiple of the IMU
    interval) from ``start`` (default: one interval in)."""
    t_all = np.asarray(truth.t)
    dt = float(t_all[1] - t_all[0])
    step = round(interval / dt)
    if step < 1 or abs(step * dt - interval) > 1e-9 * max(1.0, interval):
        raise ValueError(f"interval={interval} s must be a whole multiple of the IMU interval {dt} s")
    first = step if start is None else round(start / dt)
    return np.arange(first, t_all.shape[0], step)


def _noisy(key, truth, idx: np.ndarray, sig: np.ndarray, available: np.ndarray) -> Fixes:
    noise = jnp.asarray(sig) * jax.random.normal(key, sig.shape)
    lat, h = truth.lat[idx], truth.h[idx]
    M, N = earth.radii(lat)
    return Fixes(
        jnp.asarray(idx), truth.t[idx],
        lat + noise[:, 0] / (M + h), truth.lon[idx] + noise[:, 1] / ((N + h) * jnp.cos(lat)), h - noise[:, 2],
        jnp.asarray(sig), jnp.asarray(available),
    )


def fixes(key: Array, truth, interval: float, sigma: tuple[float, float, float] = rtk_sigma(),
          outages: Sequence[tuple[float, float]] = (), degraded: Sequence[tuple[float, float, float]] = (),
          start: float | None = None) -> Fixes:
    """Noisy fixes of ``truth`` every ``interval`` [s], see :func:`fix_epochs`.
    sigma: (σ_N, σ_E, σ_D) [m]. outages: (t0, t1) spans with no fix; degraded:
    (t0, t1, factor) spans where σ is multiplied by factor."""
    idx = fix_epochs(truth, interval, start)
    t = np.asarray(truth.t)[idx]
    scale = np.ones(t.shape)
    for a, b, f in degraded:
        scale = np.where(_in(t, [(a, b)]), scale * f, scale)
    return _noisy(key, truth, idx, np.asarray(sigma)[None, :] * scale[:, None], ~_in(t, outages))


def camera_fixes(key: Array, truth, rate: float = 5.0, sigma_range: tuple[float, float] = (0.004, 0.008)) -> Fixes:
    """The hand-held tests' camera positions: ``rate`` [Hz], each fix with its own σ drawn
    uniformly in ``sigma_range`` [m] (report: 0.4-0.8 cm), on every axis."""
    k1, k2 = jax.random.split(key)
    idx = fix_epochs(truth, 1.0 / rate)
    s = np.asarray(jax.random.uniform(k1, (idx.size,), minval=sigma_range[0], maxval=sigma_range[1]))
    return _noisy(k2, truth, idx, np.repeat(s[:, None], 3, axis=1), np.ones(idx.size, bool))
