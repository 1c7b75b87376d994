"""Wave correlation filter (WCF, report §2.5, eqs 29-31): fuse two solutions of one trajectory.

Two position solutions x₁, x₂ of the same path (two IMUs, each filtered on its own) share the
path and carry independent errors. Per coordinate over a segment, with G₁, G₂ their discrete
Fourier transforms, the correlation of wavenumber l is

    r_l = (Re G₁ Re G₂ + Im G₁ Im G₂) / (|G₁| |G₂|)          (eq 29; the cosine of the phase gap)

components with r_l ≥ threshold are kept in both, the others zeroed (eq 30), and the fused
solution is the inverse transform of the average of what is kept (eq 31).

What the report leaves open, and jaxnav's choices:

- **Detrending.** A trajectory is not periodic: the transform of a ramp (a straight at constant
  speed) leaks into every wavenumber, where both solutions share it, so with the raw transform
  nearly every component passes the threshold and the WCF is close to a plain average.
  ``detrend="endpoints"`` (default) removes from each solution the straight line through its
  own first and last sample; each residual is then zero at both ends, so its periodic extension
  is continuous and leaks little. The two lines are averaged (not filtered) and added back.
  ``"mean"`` removes each solution's mean (the DC term) and adds back the average of the two
  means; ``"none"`` is the report's formula as printed.
- **The DC term and wavenumbers where |G₁||G₂| = 0.** The DC component is real, so its r is
  ±1 and it follows the threshold like any other. Where either magnitude is zero, r is taken as
  0 (no evidence of a common component), so the component is dropped unless threshold ≤ 0.
- **Real input.** Positions are real, so the transform is ``rfft``; a negative wavenumber's
  correlation equals its positive twin's, and keeping both together keeps the output real.
- **No window.** A taper (Hann) would change the amplitudes the inverse transform returns;
  detrending by the endpoints does the job a window does here without that.
- **Segments of unequal length or with gaps.** The transform needs uniform sampling over one
  segment. Split a track at its gaps into segments; segments of one length batch under
  ``jax.vmap`` (leading axes broadcast here), and :func:`wave_correlation_segments` runs a list
  of segments of any lengths, one compiled program per distinct length.

Consequences that follow from the formula, worth knowing: threshold ≤ −1 keeps everything
(the output is the plain average); threshold > 1 keeps nothing but what detrending set aside
(with ``"endpoints"``, the average of the two chords). Identical inputs come back unchanged.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..core.inputs import concrete

Array = jax.Array

DETRENDS = ("endpoints", "mean", "none")


def _trend(x: Array, detrend: str) -> Array:
    """The part of x (..., N, d) set aside before the transform."""
    if detrend == "none":
        return jnp.zeros_like(x)
    if detrend == "mean":
        return jnp.broadcast_to(x.mean(axis=-2, keepdims=True), x.shape)
    n = x.shape[-2]
    s = jnp.linspace(0.0, 1.0, n, dtype=x.dtype)[:, None] if n > 1 else jnp.zeros((1, 1), x.dtype)
    return x[..., :1, :] + s * (x[..., -1:, :] - x[..., :1, :])


def correlation(g1: Array, g2: Array) -> Array:
    """Eq 29: r_l per component of two spectra (complex, same shape); 0 where either is 0."""
    den = jnp.abs(g1) * jnp.abs(g2)
    num = g1.real * g2.real + g1.imag * g2.imag
    safe = jnp.where(den > 0, den, 1.0)
    return jnp.where(den > 0, num / safe, 0.0)


def _check_times(t1, t2, n: int) -> None:
    """The two solutions' epochs: the same, and uniformly spaced (the transform assumes it)."""
    if t1 is None and t2 is None:
        return
    if t1 is None or t2 is None:
        raise ValueError("pass both t1 and t2 (the epochs of x1 and x2), or neither")
    a, b = concrete(t1), concrete(t2)
    if a is None or b is None:
        return
    for name, t in (("t1", a), ("t2", b)):
        if t.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), one epoch per sample, got {t.shape}")
    if not np.allclose(a, b, rtol=0, atol=1e-9 * max(1.0, float(np.abs(a).max()))):
        raise ValueError(f"t1 and t2 differ (first at sample {int(np.argmax(~np.isclose(a, b, rtol=0, atol=1e-9)))}): "
                         "bring both solutions to the same epochs first")
    d = np.diff(a)
    if np.any(d <= 0) or np.ptp(d) > 1e-6 * np.median(d):
        raise ValueError("t1 must be strictly increasing and uniformly spaced (split the track at gaps, "
                         "resample irregular epochs)")


def _check(x1, x2, threshold, detrend) -> tuple[Array, Array, bool]:
    if detrend not in DETRENDS:
        raise ValueError(f"detrend must be one of {DETRENDS}, got {detrend!r}")
    a, b = jnp.asarray(x1), jnp.asarray(x2)
    for name, x in (("x1", a), ("x2", b)):
        if jnp.iscomplexobj(x):
            raise TypeError(f"{name} must be real (positions), got dtype {x.dtype}")
    if a.shape != b.shape:
        raise ValueError(f"x1 and x2 must have the same shape (the same epochs), got {a.shape} and {b.shape}")
    vector = a.ndim >= 2
    if a.ndim == 0 or a.shape[-2 if vector else -1] < 2:
        raise ValueError(f"a segment needs at least 2 samples, got shape {a.shape}")
    for name, x in (("x1", a), ("x2", b)):
        v = concrete(x)
        if v is not None and not np.all(np.isfinite(v)):
            bad = np.flatnonzero(~np.isfinite(v).reshape(-1))[:5].tolist()
            raise ValueError(f"{name} contains non-finite values at samples {bad} (flattened); split the track at gaps instead")
    t = concrete(threshold)
    if t is not None and not np.isfinite(t):
        raise ValueError(f"threshold must be finite, got {float(t)}")
    dtype = jnp.result_type(a, b, float)
    a, b = a.astype(dtype), b.astype(dtype)
    return (a, b, vector) if vector else (a[..., None], b[..., None], vector)


def wave_correlation(x1: Array, x2: Array, threshold: float | Array = 0.5, *, detrend: str = "endpoints",
                     return_kept: bool = False, t1: Array | None = None, t2: Array | None = None):
    """Fuse two solutions of one segment by the wave correlation filter (module docstring).

    Args:
      x1, x2: the two solutions at the same N uniformly spaced epochs, (..., N, d) (d
        coordinates, e.g. north/east/down metres) or (N,); leading axes are batch axes
        (segments, runs). Real, finite, N ≥ 2.
      threshold: keep wavenumbers with r_l ≥ threshold (report: 0.5); a traced scalar is fine
        (a non-finite one is refused, or, traced, gives NaN: it cannot be checked under jit).
      detrend: ``"endpoints"`` (default), ``"mean"`` or ``"none"`` (the report as printed).
      return_kept: also return the fraction of components kept per coordinate (..., d).
      t1, t2: optionally the epochs (N,) [s] of x1 and x2, checked to be the same and uniform.

    Returns:
      The fused solution, of x1's shape (and the kept fraction if asked). Differentiable in
      x1, x2 (the selection is piecewise constant in them); jit- and vmap-able.
    """
    a, b, vector = _check(x1, x2, threshold, detrend)
    _check_times(t1, t2, a.shape[-2])
    out, kept = _wcf(a, b, jnp.asarray(threshold, a.dtype), detrend)
    out = out if vector else out[..., 0]
    return (out, kept if vector else kept[..., 0]) if return_kept else out


@functools.partial(jax.jit, static_argnames="detrend")
def _wcf(a: Array, b: Array, threshold: Array, detrend: str) -> tuple[Array, Array]:
    n = a.shape[-2]
    la, lb = _trend(a, detrend), _trend(b, detrend)
    g1 = jnp.fft.rfft(a - la, axis=-2)
    g2 = jnp.fft.rfft(b - lb, axis=-2)
    keep = correlation(g1, g2) >= threshold
    fused = jnp.fft.irfft(jnp.where(keep, 0.5 * (g1 + g2), 0.0), n=n, axis=-2)
    # A traced threshold cannot be refused: a non-finite one gives NaN, not the chords-only answer.
    ok = jnp.isfinite(threshold)
    return jnp.where(ok, 0.5 * (la + lb) + fused, jnp.nan), jnp.where(ok, keep.mean(axis=-2), jnp.nan)


def wave_correlation_segments(x1: Sequence[Array], x2: Sequence[Array], threshold: float = 0.5, *,
                              detrend: str = "endpoints") -> list[Array]:
    """:func:`wave_correlation` over a list of segments of any lengths (split a track at its
    gaps): segments of equal length run as one batch. Returns the fused segments in order."""
    if len(x1) != len(x2):
        raise ValueError(f"x1 and x2 must hold the same number of segments, got {len(x1)} and {len(x2)}")
    by_shape: dict = {}
    for i, (a, b) in enumerate(zip(x1, x2)):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            raise ValueError(f"segment {i}: x1 and x2 must have the same shape, got {a.shape} and {b.shape}")
        by_shape.setdefault(a.shape, []).append(i)
    out: list = [None] * len(x1)
    for idx in by_shape.values():
        fused = wave_correlation(jnp.stack([jnp.asarray(x1[i]) for i in idx]),
                                 jnp.stack([jnp.asarray(x2[i]) for i in idx]), threshold, detrend=detrend)
        for j, i in enumerate(idx):
            out[i] = fused[j]
    return out
