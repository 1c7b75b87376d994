"""Adaptive Gaussian filters (report §2.3): a filter whose Q and/or R are re-estimated from its
innovations by an :class:`~jaxnav.filters.adaptation.Adaptation` method — by default
:class:`~jaxnav.ScaleMatching` (the model's noise times fitted scales, consistent for any
dynamics), or the report's :class:`~jaxnav.CovarianceMatching` (exact only for an observed
random walk). The methods and their carry are in :mod:`jaxnav.filters.adaptation`.

Until the window holds ``min_entries`` innovations the filter uses the model's own Q and R, so
with nothing observed an adaptive filter is the plain filter. For the Gaussian filters the
statistics are the filter's own. A particle filter has no single innovation: ``aupf`` takes
them from the Gaussian shadow of its cloud (the weighted mean and covariance of the previous
step pushed through one unscented prediction and measurement), which costs one UKF step per
time step beside the N particles'.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax.numpy as jnp
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_save_every, check_sequence, concrete
from ..core.linearization import Extended, Linearization, Unscented
from ..core.model import StateSpaceModel, Wrapped
from ..core.results import FilterResult, FilterStep
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.types import Array, Mask, Measurements
from ..core.update import condition
from .adaptation import (
    Adaptation,
    AdaptiveState,
    CovarianceMatching,
    Innovation,
    SageHusa,
    ScaleMatching,
)
from .saving import scan_saving


class AdaptedNoise(Wrapped):
    """``model`` with the adaptive layer's Q and R in place of its own where they are on; the
    model's own noise law (non-Gaussian, or an interval's) holds until then."""

    state: AdaptiveState

    def transition_cov(self, x, u):
        return self.state.q_in_force(self.model.transition_cov(x, u))

    def observation_cov(self, x, u):
        return self.state.r_in_force(self.model.observation_cov(x, u))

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


def innovation(model: StateSpaceModel, v, observed, S, C, R, m_pred, P_pred, u, conditioned: bool = True
               ) -> Innovation:
    """The window entry's statistics, with the noise of ``model`` (the unadapted one) at m_pred."""
    return Innovation(v, observed, S, C, R, model.observation_cov(m_pred, u), model.transition_cov(m_pred, u), P_pred,
                      conditioned)


def adaptive_step(model: StateSpaceModel, method: Linearization, matching: Adaptation, carry, inputs,
                  skip_empty: bool = True) -> tuple[tuple, AdaptiveStep]:
    """:func:`~jaxnav.filters.gaussian.filter_step` with the adaptive layer: carry (m, P,
    :class:`~jaxnav.filters.adaptation.AdaptiveState`)."""
    m, P, a = carry
    u, y, observed = inputs
    noisy = AdaptedNoise(model, a)
    m_pred, P_pred, C_pred, F = method.predict_jacobian(noisy, m, P, u)
    a = matching.predicted(a, P, C_pred, model.transition_cov(m, u), F)

    def update(a):
        m_f, P_f, v, S, C, R, ll = measurement_update(noisy, method, m_pred, P_pred, u, y, observed)
        return m_f, P_f, v, S, ll, matching.update(a, innovation(model, v, observed, S, C, R, m_pred, P_pred, u))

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


METHODS = {"scale": ScaleMatching, "matching": CovarianceMatching, "sage-husa": SageHusa}


def check(adaptive, n: int, m: int, mask=None) -> Adaptation:
    """The adaptation method ``adaptive`` names (an :class:`~jaxnav.filters.adaptation.Adaptation`,
    or 'scale' / 'matching' / 'sage-husa' for its defaults), refused unless its settings fit a tangent
    dimension n and a measurement of m components, and its ``min_entries`` can be reached by
    the epochs the mask (T, m) observes (when concrete)."""
    if isinstance(adaptive, str):
        if adaptive not in METHODS:
            raise ValueError(f"adaptive must be an adaptation method or one of {sorted(METHODS)}, got {adaptive!r}")
        adaptive = METHODS[adaptive]()
    if not isinstance(adaptive, Adaptation):
        raise TypeError(f"adaptive must be an adaptation method (jaxnav.ScaleMatching(...), "
                        f"jaxnav.CovarianceMatching(...)) or one of {sorted(METHODS)}, got {type(adaptive).__name__}")
    adaptive.check(n, m)
    seen = None if mask is None else concrete(mask)  # None too for a traced mask: the caller's to check
    if seen is not None:
        epochs = int(seen.reshape(len(seen), -1).any(axis=1).sum())
        if adaptive.needed > epochs:
            raise ValueError(f"adaptive.min_entries: the adaptation starts after {adaptive.needed} measurement epochs "
                             f"(min_entries, or window when None) but the run has {epochs}, so it would never start; "
                             f"lower min_entries or window")
    return adaptive


def adaptive_filter(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, method: Linearization,
                    adaptive: Adaptation = ScaleMatching(), us: Any = None, mask: Mask | None = None,
                    save_every: int = 1) -> FilterResult:
    """A Gaussian filter (the linearization ``method``) whose Q and/or R adapt to its
    innovations (what :func:`aekf` and :func:`aukf` call).

    Args:
        model: the state-space model; its Q and R are used until the window fills.
        prior: belief about x_0.
        ys: (T, m) measurements.
        method: :class:`~jaxnav.Extended`, :class:`~jaxnav.Unscented` or another linearization.
        adaptive: the adaptation method and its settings: :class:`~jaxnav.ScaleMatching`
            (default: the model's Q scaled to the innovations) or the report's
            :class:`~jaxnav.CovarianceMatching`.
        us, mask, save_every: as for :func:`~jaxnav.gaussian_filter`.

    Returns:
        A :class:`~jaxnav.FilterResult` whose ``Q`` (T, n, n) and ``R`` (T, m, m) are the
        noise covariances in force after each stored step (the model's, at the filtered mean
        with that step's controls, until the window fills). Jitted; composes with ``vmap``
        and ``grad``.
    """
    skip_empty = mask is not None
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    adaptive = check(adaptive, prior.cov.shape[-1], ys.shape[-1], mask)
    method.check(prior.cov.shape[-1])
    save_every = check_save_every(save_every, ys.shape[0])
    return checked(_run(model, method, adaptive, prior, ys, us, mask, save_every, skip_empty), "adaptive filter",
                   save_every)


def aekf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *,
         adaptive: Adaptation = ScaleMatching(), us: Any = None, mask: Mask | None = None,
         save_every: int = 1) -> FilterResult:
    """Adaptive EKF (report §2.3): :func:`~jaxnav.ekf` whose noise adapts to its innovations.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching` on Q; the
            report's is ``CovarianceMatching()``).
        us, mask, save_every: as for :func:`~jaxnav.ekf`.

    Returns:
        A :class:`~jaxnav.FilterResult` with the adapted ``Q`` and ``R`` (see
        :func:`adaptive_filter`).
    """
    return adaptive_filter(model, prior, ys, method=Extended(), adaptive=adaptive, us=us, mask=mask,
                           save_every=save_every)


def aukf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *,
         adaptive: Adaptation = ScaleMatching(), us: Any = None, mask: Mask | None = None,
         sigma_points: SigmaPointRule | None = None, save_every: int = 1) -> FilterResult:
    """Adaptive UKF (report §2.3): :func:`~jaxnav.ukf` whose noise adapts to its innovations.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching` on Q; the
            report's is ``CovarianceMatching()``).
        us, mask, save_every: as for :func:`~jaxnav.ekf`.
        sigma_points: as for :func:`~jaxnav.ukf`.

    Returns:
        A :class:`~jaxnav.FilterResult` with the adapted ``Q`` and ``R``.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    return adaptive_filter(model, prior, ys, method=Unscented(rule), adaptive=adaptive, us=us, mask=mask,
                           save_every=save_every)
