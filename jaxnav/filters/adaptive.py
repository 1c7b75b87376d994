"""Adaptive filtering by innovation-based covariance matching (report §2.3, eqs 19-24;
Mohamed & Schwarz 1999), one layer for every filter family.

Over a window of the last ``window`` innovations u_j (a ring buffer carried in the scan):

    Ĉ_k = (1/m) Σ_j u_j u_jᵀ,     R̂_k = Ĉ_k − (S_k − R_k),     Q̂_k = K_k Ĉ_k K_kᵀ,

with S_k the innovation covariance, S_k − R_k its part from the state (H P⁻ Hᵀ for the EKF)
and K_k = C_k S_k⁻¹ the gain. Q̂ is the process noise accumulated over the interval since the
previous window entry; the filter uses Q̂ / (IMU steps in that interval) per step, so a 50 Hz
model with 1 Hz fixes gets a per-step Q. Q lives in the model's tangent space (a manifold
model's error state; the INS's 21 error states).

Estimates. Ĉ is averaged component by component over the entries where both components were
observed (a step with some components masked enters with those only; a step with none enters
nothing), projected onto the positive semi-definite cone, and K Ĉ Kᵀ is then PSD by
construction; R̂ is projected as well. Each estimate's diagonal is bounded to
[floor, ceiling] (``q_floor``, …; scalars or one value per tangent / measurement component):
rows and columns above the ceiling are scaled down (which keeps the matrix PSD and its
correlations), then variance is added where the diagonal is below the floor. K Ĉ Kᵀ has rank
at most m (3 for position fixes): directions the fixes do not see get no process noise unless
the floor gives them some; a particle filter's transition density needs a positive floor.

When it is exact. For a random walk observed in full (F = I, H invertible) the steady-state
identity K S Kᵀ = P⁻ − P⁺ = Q makes Q̂ consistent; with other dynamics it is the usual
approximation (Mohamed & Schwarz drop the change of P between steps). R̂ is consistent when Q
is right.

Until the window holds ``min_entries`` innovations (default: the whole window) the filter uses
the model's own Q and R, so with nothing observed an adaptive filter is the plain filter.

For the Gaussian filters the statistics are the filter's own. A particle filter has no single
innovation: ``aupf`` takes them from the Gaussian shadow of its cloud (the weighted mean and
covariance of the previous step pushed through one unscented prediction and measurement),
which costs one UKF step per time step beside the N particles'.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_save_every, check_sequence
from ..core.linalg import cho_solve, cholesky, psd_project, symmetrize
from ..core.linearization import Extended, Linearization, Unscented
from ..core.model import StateSpaceModel, Wrapped
from ..core.results import FilterResult, FilterStep
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.types import Array, Mask, Measurements
from ..core.update import condition
from .saving import scan_saving

ADAPT = ("Q", "R", "both")


def concrete(value) -> np.ndarray | None:
    """A bound as a float NumPy array, or None when traced."""
    try:
        return np.asarray(value, float)
    except (TypeError, jax.errors.TracerArrayConversionError):
        return None


def _bools(mask) -> tuple | None:
    return None if mask is None else tuple(bool(v) for v in np.asarray(mask).ravel())


class CovarianceMatching(eqx.Module):
    """Settings of the adaptive layer (see the module docstring).

    window: m, innovations averaged (≥ 1). adapt: 'Q' (the report's), 'R' or 'both'.
    q_floor, q_ceiling: bounds on the diagonal of the per-step Q̂ (scalar or (n,), variance of
    each tangent component per step); r_floor, r_ceiling: on R̂'s diagonal (scalar or (m,));
    r_floor_scale: R̂'s diagonal is also at least this fraction of the model's own R (default
    0.01): an estimate never makes a fix exact (Ĉ − H P⁻ Hᵀ is often ≤ 0, e.g. when R starts
    too large). A measurement component observed in fewer than ``min_entries`` of the window's
    entries keeps the model's R instead of an estimate from (almost) nothing.
    min_entries: innovations in the window before the estimates replace the model's (default
    and at most: ``window``). q_mask: None (adapt all of Q), or (n,) bools, the tangent
    components Q̂ keeps (the others' rows and columns are zeroed before the bounds): with
    ``q_mask`` where the model has process noise, Q̂ stays in the model's noise structure
    instead of putting the fixes' innovations on states the model says are noise-free (the
    INS's position; see the README's cart-lab study).
    """

    window: int = eqx.field(static=True, default=20)
    adapt: str = eqx.field(static=True, default="Q")
    q_floor: Any = 0.0
    q_ceiling: Any = np.inf
    r_floor: Any = 0.0
    r_ceiling: Any = np.inf
    r_floor_scale: Any = 0.01
    min_entries: int | None = eqx.field(static=True, default=None)
    q_mask: tuple | None = eqx.field(static=True, default=None, converter=_bools)

    def __check_init__(self):
        if isinstance(self.window, bool) or not isinstance(self.window, (int, np.integer)) or self.window < 1:
            raise ValueError(f"window must be a positive integer, got {self.window!r}")
        if self.adapt not in ADAPT:
            raise ValueError(f"adapt must be one of {ADAPT}, got {self.adapt!r}")
        if self.min_entries is not None and not 1 <= self.min_entries <= self.window:
            raise ValueError(f"min_entries must be in [1, window={self.window}], got {self.min_entries!r}")
        scale = concrete(self.r_floor_scale)
        if scale is not None and (scale.ndim or not np.isfinite(scale) or not 0 <= scale < 1):
            raise ValueError(f"r_floor_scale must be a number in [0, 1) (R̂ ≥ r_floor_scale × the model's R), got "
                             f"{self.r_floor_scale!r}")
        for lo, hi in (("q_floor", "q_ceiling"), ("r_floor", "r_ceiling")):
            a, b = concrete(getattr(self, lo)), concrete(getattr(self, hi))
            if a is None or b is None:
                continue  # traced bounds: the caller's to check
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"{lo} must be finite and ≥ 0 (a variance added where the estimate is below it), got {a}")
            if np.any(np.isnan(b)):
                raise ValueError(f"{hi} must not be NaN (inf: no ceiling), got {b}")
            if np.any(a > b):
                raise ValueError(f"{lo} must not exceed {hi}, got {a} > {b}")

    @property
    def adapts_q(self) -> bool:
        return self.adapt in ("Q", "both")

    @property
    def adapts_r(self) -> bool:
        return self.adapt in ("R", "both")

    def init(self, n: int, m: int, dtype) -> "MatchingState":
        """The empty window for a tangent dimension n and measurement size m."""
        z = jnp.zeros
        return MatchingState(z((self.window, m), dtype), z((self.window, m), dtype), jnp.int32(0), jnp.int32(0),
                             z((n, n), dtype), z((m, m), dtype), jnp.asarray(False), jnp.asarray(False), jnp.int32(0))

    def update(self, state: "MatchingState", v: Array, observed: Array, S: Array, C: Array, R: Array,
               R_model: Array | None = None) -> "MatchingState":
        """Enter the innovation v (m,) of the observed components (m,) bool and re-estimate Q and
        R from the window, with this step's innovation covariance S (m, m), state-measurement
        cross-covariance C (n, m), the R (m, m) inside S and the model's own R (m, m) (default:
        R), which sets R̂'s floor."""
        o = observed.astype(v.dtype)
        entered = jnp.any(observed)
        head = state.head
        s = MatchingState(state.innovations.at[head].set(v * o), state.observed.at[head].set(o),
                          (head + 1) % self.window, state.count + 1, state.Q, state.R, state.q_on, state.r_on,
                          state.steps)
        s = jax.tree_util.tree_map(lambda new, old: jnp.where(entered, new, old), s, state)
        active = entered & (s.count >= (self.window if self.min_entries is None else self.min_entries))
        # Everything below is selected away while inactive: keep its inputs harmless there so
        # no NaN reaches a derivative through the unselected branch.
        C_hat = psd_project(jnp.where(active, window_cov(s), jnp.eye(v.shape[0], dtype=v.dtype)))
        Q, R, q_on, r_on = s.Q, s.R, s.q_on, s.r_on
        if self.adapts_q:
            both = observed[:, None] & observed[None, :]
            S_obs = jnp.where(both, S, jnp.eye(S.shape[-1], dtype=S.dtype))
            K = cho_solve(cholesky(S_obs), (C * o[None, :]).T).T  # (n, m), zero columns where unobserved
            steps = jnp.maximum(s.steps, 1).astype(v.dtype)
            Q_hat = symmetrize(K @ C_hat @ K.T) / steps
            if self.q_mask is not None:  # a principal submatrix: still PSD
                keep = jnp.asarray(self.q_mask)
                Q_hat = Q_hat * (keep[:, None] & keep[None, :])
            Q_hat = bound(Q_hat, self.q_floor, self.q_ceiling)
            Q, q_on = jnp.where(active, Q_hat, Q), q_on | active
        if self.adapts_r:
            R_model = R if R_model is None else R_model
            R_hat = psd_project(C_hat - (S - R))
            # a component observed in fewer window entries than the estimates need (min_entries)
            # keeps the model's R: block-diagonal with the estimated block, so still PSD
            need = self.window if self.min_entries is None else self.min_entries
            seen = s.observed.sum(axis=0) >= need
            both = seen[:, None] & seen[None, :]
            R_hat = jnp.where(both, R_hat, jnp.where(~seen[:, None] & ~seen[None, :], R_model, 0.0))
            floor = jnp.maximum(jnp.asarray(self.r_floor, v.dtype), self.r_floor_scale * jnp.diagonal(R_model))
            R_hat = bound(R_hat, floor, self.r_ceiling)
            R, r_on = jnp.where(active, R_hat, R), r_on | active
        return MatchingState(s.innovations, s.observed, s.head, s.count, Q, R, q_on, r_on,
                             jnp.where(entered, 0, s.steps))


class MatchingState(eqx.Module):
    """The adaptive layer's carry: innovations (W, m) and observed (W, m) (1.0 where observed)
    of the last W window entries, head () the next slot, count () entries so far; Q (n, n)
    (per step) and R (m, m), the estimates in force where q_on / r_on (); steps (): predictions
    since the last window entry."""

    innovations: Array
    observed: Array
    head: Array
    count: Array
    Q: Array
    R: Array
    q_on: Array
    r_on: Array
    steps: Array

    def tick(self) -> "MatchingState":
        """One more prediction since the last entry."""
        return eqx.tree_at(lambda s: s.steps, self, self.steps + 1)


def window_cov(state: MatchingState) -> Array:
    """Ĉ (m, m): Σ u uᵀ over the window, each entry divided by the number of window entries in
    which both its components were observed (an entry never observed stays 0)."""
    U, seen = state.innovations, state.observed
    return (U.T @ U) / jnp.maximum(seen.T @ seen, 1.0)


def bound(M: Array, floor, ceiling) -> Array:
    """M (k, k) PSD with its diagonal brought into [floor, ceiling] (scalars or (k,)): rows and
    columns whose variance exceeds the ceiling are scaled down, then variance is added to the
    diagonal entries below the floor. The result stays PSD."""
    d = jnp.diagonal(M)
    floor = jnp.broadcast_to(jnp.asarray(floor, M.dtype), d.shape)
    ceiling = jnp.broadcast_to(jnp.asarray(ceiling, M.dtype), d.shape)
    positive = d > 0
    ratio = jnp.where(positive, jnp.minimum(ceiling, d) / jnp.where(positive, d, 1.0), 1.0)
    s = jnp.sqrt(ratio)
    M = M * s[:, None] * s[None, :]
    return M + jnp.diag(jnp.maximum(floor - jnp.diagonal(M), 0.0))


class AdaptedNoise(Wrapped):
    """``model`` with the adaptive layer's Q and R in place of its own where they are on; the
    model's own noise law (non-Gaussian, or an interval's) holds until then."""

    state: MatchingState

    def transition_cov(self, x, u):
        return jnp.where(self.state.q_on, self.state.Q, self.model.transition_cov(x, u))

    def observation_cov(self, x, u):
        return jnp.where(self.state.r_on, self.state.R, self.model.observation_cov(x, u))

    def transition_from_noise(self, x, u, eps):
        return jnp.where(self.state.q_on, super().transition_from_noise(x, u, eps),
                         self.model.transition_from_noise(x, u, eps))

    def transition_log_prob(self, x2, x, u):
        return jnp.where(self.state.q_on, super().transition_log_prob(x2, x, u),
                         self.model.transition_log_prob(x2, x, u))

    def observation_log_prob(self, y, x, u, observed):
        return jnp.where(self.state.r_on, super().observation_log_prob(y, x, u, observed),
                         self.model.observation_log_prob(y, x, u, observed))


def measurement_update(model: StateSpaceModel, method: Linearization, m_pred, P_pred, u, y, observed):
    """A Kalman update and the statistics the adaptive layer needs: (m_f, P_f, v, S, C, R, ll)."""
    y_hat, S, C, H = method.measure(model, m_pred, P_pred, u)
    R = model.observation_cov(m_pred, u)
    m_f, P_f, v, ll = condition(model, m_pred, P_pred, y, observed, y_hat, S, C, H, None if H is None else R)
    return m_f, P_f, v, S, C, R, ll


def in_force(model: AdaptedNoise, x, u) -> tuple[Array, Array]:
    """The (Q, R) the next step uses: the adapted ones, else the model's at x with controls u."""
    return model.transition_cov(x, u), model.observation_cov(x, u)


class AdaptiveStep(FilterStep):
    """A :class:`~jaxnav.core.results.FilterStep` with the Q (n, n) and R (m, m) in force
    after the step."""

    Q: Array
    R: Array


def adaptive_step(model: StateSpaceModel, method: Linearization, matching: CovarianceMatching, carry, inputs,
                  skip_empty: bool = True) -> tuple[tuple, AdaptiveStep]:
    """:func:`~jaxnav.filters.gaussian.filter_step` with the adaptive layer: carry (m, P,
    :class:`MatchingState`)."""
    m, P, a = carry
    u, y, observed = inputs
    noisy = AdaptedNoise(model, a)
    m_pred, P_pred, _ = method.predict(noisy, m, P, u)
    a = a.tick()

    def update(a):
        m_f, P_f, v, S, C, R, ll = measurement_update(noisy, method, m_pred, P_pred, u, y, observed)
        return m_f, P_f, v, S, ll, matching.update(a, v, observed, S, C, R, model.observation_cov(m_pred, u))

    def skip(a):
        k = y.shape[-1]
        return m_pred, P_pred, jnp.zeros_like(y), jnp.zeros((k, k), P.dtype), jnp.zeros((), P.dtype), a

    if skip_empty:
        m_f, P_f, v, S, ll, a = lax.cond(jnp.any(observed), update, skip, a)
    else:
        m_f, P_f, v, S, ll, a = update(a)
    Q, R = in_force(AdaptedNoise(model, a), m_f, u)
    return (m_f, P_f, a), AdaptiveStep(m_f, P_f, m_pred, P_pred, v, S, ll, Q, R)


def result_of(o: AdaptiveStep, save_every: int = 1) -> FilterResult:
    """The :class:`~jaxnav.FilterResult` of stacked adaptive steps."""
    return FilterResult(o.mean, o.cov, o.pred_mean, o.pred_cov, o.innovation, o.innovation_cov, o.log_likelihood,
                        o.log_likelihood.sum(), Q=o.Q, R=o.R, save_every=save_every)


@eqx.filter_jit
def _run(model, method, matching, prior, ys, us, mask, save_every: int = 1, skip_empty: bool = True) -> FilterResult:
    def step(carry, inputs):
        return adaptive_step(model, method, matching, carry, inputs, skip_empty)

    init = (prior.mean, prior.cov, matching.init(prior.cov.shape[-1], ys.shape[-1], prior.cov.dtype))
    return result_of(scan_saving(step, init, (us, ys, mask), save_every)[1], save_every)


def check(adaptive, n: int, m: int) -> None:
    """Refuse anything but :class:`CovarianceMatching` settings that fit a tangent dimension n
    and a measurement of m components."""
    if not isinstance(adaptive, CovarianceMatching):
        raise TypeError(f"adaptive must be a CovarianceMatching, got {type(adaptive).__name__}")
    if adaptive.q_mask is not None and len(adaptive.q_mask) != n:
        raise ValueError(f"adaptive.q_mask must have one entry per tangent component ({n}), got {len(adaptive.q_mask)}")
    for name, size, what in (("q_floor", n, "tangent"), ("q_ceiling", n, "tangent"), ("r_floor", m, "measurement"),
                             ("r_ceiling", m, "measurement")):
        v = concrete(getattr(adaptive, name))
        if v is not None and v.ndim and v.shape != (size,):
            raise ValueError(f"adaptive.{name} must be a scalar or one value per {what} component ({size},), got "
                             f"shape {v.shape}")



def adaptive_filter(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, method: Linearization,
                    adaptive: CovarianceMatching = CovarianceMatching(), us: Any = None, mask: Mask | None = None,
                    save_every: int = 1) -> FilterResult:
    """A Gaussian filter (the linearization ``method``) whose Q and/or R adapt by covariance
    matching (what :func:`aekf` and :func:`aukf` call).

    Args:
        model: the state-space model; its Q and R are used until the window fills.
        prior: belief about x_0.
        ys: (T, m) measurements.
        method: :class:`~jaxnav.Extended`, :class:`~jaxnav.Unscented` or another linearization.
        adaptive: the :class:`CovarianceMatching` settings (window, what to adapt, bounds).
        us, mask, save_every: as for :func:`~jaxnav.gaussian_filter`.

    Returns:
        A :class:`~jaxnav.FilterResult` whose ``Q`` (T, n, n) and ``R`` (T, m, m) are the
        noise covariances in force after each stored step (the model's, at the filtered mean
        with that step's controls, until the window fills). Jitted; composes with ``vmap``
        and ``grad``.
    """
    skip_empty = mask is not None
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    check(adaptive, prior.cov.shape[-1], ys.shape[-1])
    method.check(prior.cov.shape[-1])
    save_every = check_save_every(save_every, ys.shape[0])
    return checked(_run(model, method, adaptive, prior, ys, us, mask, save_every, skip_empty), "adaptive filter",
                   save_every)


def aekf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *,
         adaptive: CovarianceMatching = CovarianceMatching(), us: Any = None, mask: Mask | None = None,
         save_every: int = 1) -> FilterResult:
    """Adaptive EKF (report §2.3): :func:`~jaxnav.ekf` with covariance matching.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        adaptive: the :class:`CovarianceMatching` settings.
        us, mask, save_every: as for :func:`~jaxnav.ekf`.

    Returns:
        A :class:`~jaxnav.FilterResult` with the adapted ``Q`` and ``R`` (see
        :func:`adaptive_filter`).
    """
    return adaptive_filter(model, prior, ys, method=Extended(), adaptive=adaptive, us=us, mask=mask,
                           save_every=save_every)


def aukf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *,
         adaptive: CovarianceMatching = CovarianceMatching(), us: Any = None, mask: Mask | None = None,
         sigma_points: SigmaPointRule | None = None, save_every: int = 1) -> FilterResult:
    """Adaptive UKF (report §2.3): :func:`~jaxnav.ukf` with covariance matching.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        adaptive: the :class:`CovarianceMatching` settings.
        us, mask, save_every: as for :func:`~jaxnav.ekf`.
        sigma_points: as for :func:`~jaxnav.ukf`.

    Returns:
        A :class:`~jaxnav.FilterResult` with the adapted ``Q`` and ``R``.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return adaptive_filter(model, prior, ys, method=Unscented(rule), adaptive=adaptive, us=us, mask=mask,
                           save_every=save_every)
