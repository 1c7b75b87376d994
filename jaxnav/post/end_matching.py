"""End-matching (report §2.6, eqs 32-33): remove a free-inertial interval's bias and trend.

Over an outage [t₀, t₁] an INS solution drifts from the truth. The GNSS fixes at the outage's
ends (and, if given, a few more just outside it) measure the drift there: Δ_j = x_GNSS(t_j) −
x_INS(t_j). Per coordinate, a bias b and a trend m are fitted to them by (weighted) least
squares, Δ(t) ≈ b + m (t − t₀) (eq 32, X = (AᵀA)⁻¹AᵀY, eq 33), and the fitted line is added to
the solution over the interval. With one fix at each end the line passes through both
differences, so the corrected solution lands on the fixes at both ends; what stays is the
drift's curvature (for a constant acceleration error, at most a quarter of its end value, in
the middle of the outage).

The INS value to compare with a fix is the solution *as it stood* at that fix: at the outage's
start the updated solution, at its end the free-inertial prediction before the fix is applied
(``x_at_ends`` passes these when ``x`` cannot give both, e.g. a filter's output where the
start fix is already applied and the end fix not yet).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..core.inputs import concrete

Array = jax.Array


def fit_line(s: Array, d: Array, w: Array) -> tuple[Array, Array]:
    """Weighted least-squares line d ≈ b + m s per outage and coordinate: s (M, P) times from
    each outage's start [s], d (M, P, k) differences, w (M, P) weights. Returns b, m (M, k)."""
    S0, S1, S2 = w.sum(-1), (w * s).sum(-1), (w * s * s).sum(-1)
    Y0 = jnp.einsum("mp,mpk->mk", w, d)
    Y1 = jnp.einsum("mp,mpk->mk", w * s, d)
    det = (S0 * S2 - S1 * S1)[:, None]
    return (S2[:, None] * Y0 - S1[:, None] * Y1) / det, (S0[:, None] * Y1 - S1[:, None] * Y0) / det


def _interp(t: Array, x: Array, tq: Array) -> Array:
    """x (N, k) at times tq (...,) by linear interpolation in t (N,)."""
    return jax.vmap(lambda col: jnp.interp(tq, t, col), in_axes=1, out_axes=-1)(x)


@jax.jit
def _end_match(t, x, t_ends, x_ends, x_at_ends, spans, weights):
    b, m = fit_line(t_ends - spans[:, :1], x_ends - x_at_ends, weights)
    # each epoch's outage: the last one started at or before it (spans are sorted); a count of
    # starts is O(N + M), where a search per epoch costs 10x more on long records
    started = jnp.zeros(t.shape[0], jnp.int32).at[jnp.searchsorted(t, spans[:, 0], side="left")].add(1)
    i = jnp.clip(jnp.cumsum(started) - 1, 0, spans.shape[0] - 1)
    inside = (t >= spans[i, 0]) & (t <= spans[i, 1])
    line = b[i] + m[i] * (t - spans[i, 0])[:, None]
    return x + jnp.where(inside[:, None], line, 0.0), b, m


def end_match(t: Array, x: Array, t_ends: Array, x_ends: Array, *, x_at_ends: Array | None = None,
              spans: Array | None = None, weights: Array | None = None, return_fit: bool = False):
    """End-match a solution over M outages at once (module docstring).

    Args:
      t: epochs of the solution (N,) [s], strictly increasing.
      x: the solution (N, k) (or (N,)), e.g. NED metres, finite.
      t_ends: times of the fit points of each outage (M, P), P ≥ 2: its two end fixes, or more
        fixes just outside it; each outage needs a fit point at or before its span's start and
        one at or after its end.
      x_ends: the GNSS positions at those points (M, P, k) (or (M, P)).
      x_at_ends: the solution at those points (M, P, k); default: ``x`` interpolated linearly
        at ``t_ends`` (which must then lie within ``t``).
      spans: the interval each outage corrects (M, 2) [s], inclusive; outages may share an end
        epoch (the fix between them), which then takes the later outage's correction, as fits
        a filter's output (updated at its fixes); default: from the first to the last fit point
        of each row.
      weights: (M, P) non-negative weights of the fit points (0: no such point, for rows with
        fewer points); default all 1.
      return_fit: also return the fitted bias b (M, k) [x's unit] and trend m (M, k) [per s].

    Returns:
      The corrected solution, of x's shape; x unchanged outside every span.
    """
    t = jnp.asarray(t)
    x = jnp.asarray(x)
    vector = x.ndim == 2
    dtype = jnp.result_type(t, x, float)
    t, x = t.astype(dtype), (x if vector else x[:, None]).astype(dtype)
    t_ends = jnp.asarray(t_ends, dtype)
    x_ends = jnp.asarray(x_ends, dtype)
    x_ends = x_ends if vector else x_ends[..., None]
    if t.ndim != 1 or x.ndim != 2 or x.shape[0] != t.shape[0]:
        raise ValueError(f"x must have shape (N,) or (N, k) with N = len(t) = {t.shape[0]}, got {x.shape}")
    if t_ends.ndim != 2 or t_ends.shape[1] < 2:
        raise ValueError(f"t_ends must have shape (M, P) with P >= 2 fit points per outage, got {t_ends.shape}")
    M, P = t_ends.shape
    if x_ends.shape != (M, P, x.shape[1]):
        raise ValueError(f"x_ends must have shape {(M, P, x.shape[1]) if vector else (M, P)}, got {tuple(x_ends.shape)}")
    if x_at_ends is None:
        x_at_ends = _interp(t, x, t_ends)
        interp = True
    else:
        x_at_ends = jnp.asarray(x_at_ends, dtype)
        x_at_ends = x_at_ends if vector else x_at_ends[..., None]
        if x_at_ends.shape != x_ends.shape:
            raise ValueError(f"x_at_ends must have x_ends's shape {tuple(x_ends.shape)}, got {tuple(x_at_ends.shape)}")
        interp = False
    spans = jnp.stack([t_ends.min(axis=1), t_ends.max(axis=1)], axis=1) if spans is None else jnp.asarray(spans, dtype)
    if spans.shape != (M, 2):
        raise ValueError(f"spans must have shape (M, 2) = ({M}, 2), got {tuple(spans.shape)}")
    weights = jnp.ones((M, P), dtype) if weights is None else jnp.asarray(weights, dtype)
    if weights.shape != (M, P):
        raise ValueError(f"weights must have shape (M, P) = ({M}, {P}), got {tuple(weights.shape)}")
    _check_values(t, x, t_ends, x_ends, x_at_ends, spans, weights, interp)
    order = jnp.argsort(spans[:, 0])
    out, b, m = _end_match(t, x, t_ends[order], x_ends[order], x_at_ends[order], spans[order], weights[order])
    out = out if vector else out[:, 0]
    if not return_fit:
        return out
    inv = jnp.argsort(order)
    b, m = b[inv], m[inv]
    return out, (b, m) if vector else (b[:, 0], m[:, 0])


def _check_values(t, x, t_ends, x_ends, x_at_ends, spans, weights, interp: bool) -> None:
    """Value checks on concrete inputs (skipped for tracers), each naming the argument."""
    tv, xv, te, xe, xa, sp, w = (concrete(a) for a in (t, x, t_ends, x_ends, x_at_ends, spans, weights))
    if tv is not None:
        if not np.all(np.isfinite(tv)):
            raise ValueError("t contains non-finite values")
        if np.any(np.diff(tv) <= 0):
            raise ValueError(f"t must be strictly increasing; it is not at index {int(np.argmax(np.diff(tv) <= 0)) + 1}")
    if xv is not None and not np.all(np.isfinite(xv)):
        raise ValueError(f"x contains non-finite values at epochs {np.flatnonzero(~np.isfinite(xv).all(axis=1))[:5].tolist()}")
    if w is not None and (not np.all(np.isfinite(w)) or np.any(w < 0)):
        raise ValueError("weights must be finite and non-negative")
    if te is None or sp is None or w is None:
        return
    used = w > 0
    for name, a in (("t_ends", te[..., None]), ("x_ends", xe), ("x_at_ends", xa)):
        if a is not None and not np.all(np.isfinite(a)[used]):
            m = int(np.flatnonzero(~np.isfinite(a).all(axis=-1) & used)[0] // te.shape[1])
            raise ValueError(f"{name} is non-finite at a fit point of outage {m}: an outage needs a fix at each end")
    if np.any(sp[:, 1] < sp[:, 0]):
        raise ValueError(f"spans must have start <= end; outage {int(np.argmax(sp[:, 1] < sp[:, 0]))} does not")
    tol = 1e-9 * max(1.0, float(np.abs(te).max()))
    before = (used & (te <= sp[:, :1] + tol)).any(axis=1)
    after = (used & (te >= sp[:, 1:] - tol)).any(axis=1)
    lone = np.flatnonzero(~(before & after))
    if lone.size:
        raise ValueError(f"outage {int(lone[0])} (span {sp[lone[0]].tolist()}) has no fit point at "
                         f"{'its start' if not before[lone[0]] else 'its end'}: an outage needs a fix at each end")
    t_used = np.where(used, te, np.nan)
    flat = np.flatnonzero(np.nanmax(t_used, axis=1) - np.nanmin(t_used, axis=1) <= tol)
    if flat.size:
        raise ValueError(f"outage {int(flat[0])}'s fit points all lie at t = {float(np.nanmin(t_used[flat[0]]))!r}: a line "
                         "through them is undetermined (a zero-length outage); drop it or give fit points at two times")
    o = np.argsort(sp[:, 0])
    if np.any(sp[o][1:, 0] < sp[o][:-1, 1]):
        raise ValueError("spans overlap: outages may share an end epoch, no more")
    if interp and tv is not None and (te[used].min() < tv[0] - tol or te[used].max() > tv[-1] + tol):
        raise ValueError(f"t_ends must lie within t ([{tv[0]}, {tv[-1]}]) to read x there; pass x_at_ends otherwise")
