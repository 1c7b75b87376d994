"""Neural-network-aided adaptive filtering (report §2.3.1; the smoothers NN-AEKS and NN-AUKS over it are
in :mod:`jaxnav.smoothers.adaptive`).

While fixes arrive, a network learns the map from the platform's dynamics to the filter's
innovations; during an outage its predicted innovations stand in for the missing ones in the
covariance-matching window (:mod:`jaxnav.filters.adaptive`), so Q keeps adapting to the
dynamics (eq 24) where the plain adaptive filter has nothing to adapt with.

The filter is causal, as the report's: the network is trained inside the filter's scan, at each
fix, on a ring buffer of the most recent (features, innovation) pairs, and the network used at
step k has been trained on pairs from steps ≤ k only. At each fix: the features of the
predicted state (against the state at the previous fix or aid epoch) and the innovation enter
the buffer, and Levenberg-Marquardt runs from the current weights (``train_steps`` iterations
at most, none when the buffer's mean squared error is already below ``tol``). At each *aid
epoch* (a step where a fix is expected but missing, e.g. the withheld fixes of an outage), once
the buffer holds ``min_pairs`` pairs, the network's innovation enters the window as if
observed, with the gain of the predicted moments at that step. Before that (and at aid epochs
while untrained) Q comes from the plain adaptive rule.

Branches are chosen per step by ``lax.switch`` on the mask and the aid epochs; under ``vmap``
over runs that share them (the usual Monte Carlo, where runs differ by noise, not by schedule)
the switch stays a switch and training runs only at fixes.
"""

from __future__ import annotations

import inspect

from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..core.gaussian import Gaussian
from ..core.health import checked
from ..core.inputs import check_save_every, check_sequence
from ..core.linearization import Linearization
from ..core.model import StateSpaceModel
from ..core.results import FilterResult
from ..core.types import Array, Mask, Measurements
from ..learn.network import Network, fit_network
from .adaptive import (Adaptation, AdaptedNoise, AdaptiveStep, ScaleMatching, check, in_force, innovation,
                       measurement_update, result_of)
from .saving import scan_saving


class InnovationNetwork(eqx.Module):
    """The network aid of an NN-aided adaptive filter.

    network: the initial :class:`~jaxnav.learn.network.Network` (its inputs match the features,
    its outputs the measurement; its ``slope`` is eq 25's a). features: a static function
    ``(x, x_last) -> (d,)`` of the predicted state x (nx,) and the state at the previous fix or
    aid epoch, or ``(x, x_last, u) -> (d,)`` to see the step's controls u as well
    (:func:`jaxnav.nav.ins_model.dynamics_features` gives the report's 9 for the INS).
    buffer: pairs kept (the most recent). min_pairs: pairs before the network may stand in.
    train_steps: the cap on Levenberg-Marquardt iterations per fix. tol: the report's error
    threshold, compared with the mean squared innovation error over the buffer's filled slots:
    a fix whose error is already below it does not train, training stops on reaching it, and
    with tol > 0 the network stands in only if the last fix's training reached it (the result's
    ``reached`` says so per fix); tol = 0: no threshold, the cap alone stops training and
    "trained" means min_pairs pairs. max_sigma: the network's innovation is clipped to
    ±max_sigma·√S_ii of the filter's predicted innovation covariance (None: not clipped, the
    report's rule): trained on the few fixes before an outage the network extrapolates, and
    an unclipped prediction many σ off inflates Q̂. pairs: a :class:`Pairs` buffer to start from
    (:meth:`Pairs.of`: pairs gathered elsewhere, other runs of the same course, say), its
    length ``buffer``; None: empty. With ``min_pairs`` of them and tol = 0 the network (trained
    on them beforehand, as the caller should) may stand in before the run's first fix.
    """

    network: Network
    features: Callable = eqx.field(static=True)
    buffer: int = eqx.field(static=True, default=50)
    min_pairs: int = eqx.field(static=True, default=10)
    train_steps: int = eqx.field(static=True, default=10)
    tol: float = 0.0
    max_sigma: float | None = eqx.field(static=True, default=3.0)
    pairs: "Pairs | None" = None

    def __check_init__(self):
        if self.max_sigma is not None and not self.max_sigma > 0:
            raise ValueError(f"max_sigma must be positive or None, got {self.max_sigma!r}")
        for name in ("buffer", "min_pairs", "train_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if self.min_pairs > self.buffer:
            raise ValueError(f"min_pairs ({self.min_pairs}) must not exceed buffer ({self.buffer})")
        if not isinstance(self.network, Network):
            raise TypeError(f"network must be a jaxnav.learn.network.Network, got {type(self.network).__name__}")


class Pairs(eqx.Module):
    """The training buffer: inputs (B, d), targets (B, m), weights (B, m) (0: empty or
    unobserved), head () the next slot, count () pairs so far."""

    inputs: Array
    targets: Array
    weights: Array
    head: Array
    count: Array

    @classmethod
    def of(cls, inputs: Array, targets: Array, buffer: int, weights: Array | None = None) -> "Pairs":
        """A buffer of length ``buffer`` holding the last ``buffer`` of the pairs inputs (N, d),
        targets (N, m) (weights (N, m), default 1), as if pushed in order."""
        inputs, targets = jnp.asarray(inputs), jnp.asarray(targets)
        weights = jnp.ones_like(targets) if weights is None else jnp.asarray(weights, targets.dtype)
        n = inputs.shape[0]
        keep = min(n, buffer)
        slots = (jnp.arange(n - keep, n)) % buffer  # where pushing them in order leaves each
        pad = lambda a: jnp.zeros((buffer,) + a.shape[1:], a.dtype).at[slots].set(a[n - keep:])  # noqa: E731
        return cls(pad(inputs), pad(targets), pad(weights), jnp.int32(n % buffer), jnp.int32(n))

    def push(self, x: Array, y: Array, w: Array) -> "Pairs":
        h = self.head
        return Pairs(self.inputs.at[h].set(x), self.targets.at[h].set(y), self.weights.at[h].set(w),
                     (h + 1) % self.inputs.shape[0], self.count + 1)


class NNStep(AdaptiveStep):
    """An :class:`~jaxnav.filters.adaptive.AdaptiveStep` with the network's predicted
    innovation (m,) (zero but at aid epochs where it stood in), its training loss () (the mean
    squared error over the buffer's filled slots after the step's training) and reached ()
    (at a fix: whether that training reached the threshold ``tol``)."""

    predicted: Array
    loss: Array
    reached: Array


class NNAidedResult(eqx.Module):
    """What :func:`nn_adaptive_filter` returns: filter (a :class:`~jaxnav.FilterResult` with
    the adapted Q and R); predicted (T, m): the network's innovations at the aid epochs where
    it stood in (zero elsewhere); loss (T,): the training loss over the buffer's filled slots
    after each stored step; reached (T,) bool: at each fix, whether its training reached the
    threshold (False elsewhere); network: the network after the last step."""

    filter: FilterResult
    predicted: Array
    loss: Array
    reached: Array
    network: Network

    # The filter's fields read through, so ``filt, smooth = nn_aeks(...)`` is used as ``aeks``'s
    # pair is: ``filt.mean``, ``filt.Q``, ... (the network's extras beside them).
    mean = property(lambda self: self.filter.mean)
    cov = property(lambda self: self.filter.cov)
    pred_mean = property(lambda self: self.filter.pred_mean)
    pred_cov = property(lambda self: self.filter.pred_cov)
    innovation = property(lambda self: self.filter.innovation)
    innovation_cov = property(lambda self: self.filter.innovation_cov)
    log_likelihood_steps = property(lambda self: self.filter.log_likelihood_steps)
    log_likelihood = property(lambda self: self.filter.log_likelihood)
    Q = property(lambda self: self.filter.Q)
    R = property(lambda self: self.filter.R)


def _features(aid: InnovationNetwork, x, x_last, u) -> Array:
    """The network's inputs: ``features(x, x_last)``, or ``features(x, x_last, u)`` where the
    function takes the step's controls too (an IMU's increments, say)."""
    try:
        takes_u = len(inspect.signature(aid.features).parameters) >= 3
    except (TypeError, ValueError):  # a builtin or a callable without a signature
        takes_u = False
    return aid.features(x, x_last, u) if takes_u else aid.features(x, x_last)


def _step(model, method, matching, aid, net_static, carry, inputs):
    m, P, a, net_dyn, pairs, x_last, loss, ready = carry
    u, y, observed, at_aid = inputs
    noisy = AdaptedNoise(model, a)
    net = eqx.combine(net_dyn, net_static)
    m_pred, P_pred, C_pred, F = method.predict_jacobian(noisy, m, P, u)
    k = y.shape[-1]
    nothing = (jnp.zeros_like(y), jnp.zeros((k, k), P.dtype), jnp.zeros((), P.dtype))  # v, S, ll

    no = jnp.asarray(False)

    def skip(a):
        return (m_pred, P_pred, *nothing, a, net_dyn, pairs, x_last, nothing[0], loss, ready, no)

    def fix(a):
        m_f, P_f, v, S, C, R, ll = measurement_update(noisy, method, m_pred, P_pred, u, y, observed)
        new_pairs = pairs.push(_features(aid, m_pred, x_last, u), v, observed.astype(v.dtype))
        fit = fit_network(net, new_pairs.inputs, new_pairs.targets, new_pairs.weights, max_steps=aid.train_steps,
                          tol=aid.tol)
        dyn = eqx.partition(fit.params, eqx.is_inexact_array)[0]
        a = matching.update(a, innovation(model, v, observed, S, C, R, m_pred, P_pred, u))
        # trained: the buffer holds min_pairs pairs and (with a threshold) this fit reached it
        trained = (new_pairs.count >= aid.min_pairs) & ((aid.tol <= 0) | fit.reached)
        return m_f, P_f, v, S, ll, a, dyn, new_pairs, m_f, nothing[0], fit.loss, trained, fit.reached

    def stand_in(a):  # only a network that is trained (``ready``, set at the last fix) stands in
        _, S, C, _ = method.measure(noisy, m_pred, P_pred, u)
        v_hat = net(_features(aid, m_pred, x_last, u))  # features only at fixes and aid epochs, not every step
        if aid.max_sigma is not None:
            limit = aid.max_sigma * jnp.sqrt(jnp.diagonal(S))
            v_hat = jnp.clip(v_hat, -limit, limit)
        v_hat = jnp.where(ready, v_hat, 0.0)
        a = matching.update(a, innovation(model, v_hat, jnp.broadcast_to(ready, (k,)), S, C,
                                          noisy.observation_cov(m_pred, u), m_pred, P_pred, u, conditioned=False))
        return (m_pred, P_pred, *nothing, a, net_dyn, pairs, m_pred, v_hat, loss, ready, no)

    branch = jnp.where(jnp.any(observed), 1, jnp.where(at_aid, 2, 0))
    a = matching.predicted(a, P, C_pred, model.transition_cov(m, u), F)
    m_f, P_f, v, S, ll, a, net_dyn, pairs, x_last, v_hat, loss, ready, reached = lax.switch(
        branch, (skip, fix, stand_in), a)
    Q, R = in_force(AdaptedNoise(model, a), m_f, u)
    return ((m_f, P_f, a, net_dyn, pairs, x_last, loss, ready),
            NNStep(m_f, P_f, m_pred, P_pred, v, S, ll, Q, R, v_hat, loss, reached))


@eqx.filter_jit
def _run(model, method, matching, aid, prior, ys, us, mask, aid_epochs, save_every: int) -> NNAidedResult:
    net_dyn, net_static = eqx.partition(aid.network, eqx.is_inexact_array)
    n, k, dt = prior.cov.shape[-1], ys.shape[-1], prior.cov.dtype
    u0 = jax.tree_util.tree_map(lambda v: v[0], us)
    d = jax.eval_shape(lambda x, u: _features(aid, x, x, u), prior.mean, u0).shape[-1]
    B = aid.buffer
    pairs = aid.pairs if aid.pairs is not None else Pairs(jnp.zeros((B, d), dt), jnp.zeros((B, k), dt),
                                                          jnp.zeros((B, k), dt), jnp.int32(0), jnp.int32(0))
    # A network handed a buffer of min_pairs or more may stand in from the start (without a
    # threshold: with one, only a fix's training can say it reached it).
    ready = jnp.asarray(aid.pairs is not None and aid.tol <= 0) & (pairs.count >= aid.min_pairs)
    init = (prior.mean, prior.cov, matching.init(n, k, dt), net_dyn, pairs, prior.mean, jnp.zeros((), dt), ready)

    def step(carry, inputs):
        return _step(model, method, matching, aid, net_static, carry, inputs)

    last, o = scan_saving(step, init, (us, ys, mask, aid_epochs), save_every)
    return NNAidedResult(result_of(o, save_every), o.predicted, o.loss, o.reached, eqx.combine(last[3], net_static))


def nn_adaptive_filter(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, method: Linearization,
                       aid: InnovationNetwork, aid_epochs: Mask, adaptive: Adaptation = ScaleMatching(),
                       us: Any = None, mask: Mask | None = None, save_every: int = 1) -> NNAidedResult:
    """A Gaussian filter with covariance matching whose network stands in for missing fixes
    (what :func:`~jaxnav.nn_aeks` and :func:`~jaxnav.nn_auks` run before smoothing).

    Args:
        model: the state-space model.
        prior: belief about x_0.
        ys: (T, m) measurements.
        method: :class:`~jaxnav.Extended` (NN-AEKF) or :class:`~jaxnav.Unscented` (NN-AUKF).
        aid: the :class:`InnovationNetwork` (network, features, buffer, training).
        aid_epochs: (T,) bool, the steps where a fix is expected but missing (where the mask
            also observes something, the fix wins).
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching`).
        us, mask, save_every: as for :func:`~jaxnav.gaussian_filter` (put fixes and aid
            epochs at block ends).

    Returns:
        An :class:`NNAidedResult`.
    """
    if not isinstance(aid, InnovationNetwork):
        raise TypeError(f"aid must be an InnovationNetwork, got {type(aid).__name__}")
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask)
    adaptive = check(adaptive, prior.cov.shape[-1], ys.shape[-1])  # aid epochs enter too: no epoch count
    method.check(prior.cov.shape[-1])
    T = ys.shape[0]
    aid_epochs = np.asarray(aid_epochs) if not isinstance(aid_epochs, jax.core.Tracer) else aid_epochs
    if aid_epochs.shape != (T,) or aid_epochs.dtype != bool:
        raise ValueError(f"aid_epochs must be a (T,) = ({T},) bool array, got {aid_epochs.dtype} {aid_epochs.shape}")
    save_every = check_save_every(save_every, T)
    try:
        u0 = jax.tree_util.tree_map(lambda v: v[0], us)
        f = jax.eval_shape(lambda x, u: _features(aid, x, x, u), prior.mean, u0)
    except Exception as e:  # the user's function: say what it is called with
        raise ValueError(f"aid.features must be a function (x, x_last) -> (d,) of two states shaped like prior.mean "
                         f"{tuple(prior.mean.shape)} (or (x, x_last, u) with one step's controls u); calling it "
                         f"failed: {type(e).__name__}: {e}") from e
    if not hasattr(f, "shape"):
        raise ValueError(f"aid.features must return one array (d,), got {type(f).__name__}")
    width_in, width_out = aid.network.layers[0].in_features, aid.network.layers[-1].out_features
    if f.shape != (width_in,) or width_out != ys.shape[-1]:
        raise ValueError(f"the network maps {width_in} inputs to {width_out} outputs, but the features have shape "
                         f"{f.shape} and the measurement {ys.shape[-1]} components")
    if aid.pairs is not None and (aid.pairs.inputs.shape != (aid.buffer, f.shape[0])
                                  or aid.pairs.targets.shape != (aid.buffer, ys.shape[-1])):
        raise ValueError(f"aid.pairs must hold ({aid.buffer}, {f.shape[0]}) inputs and ({aid.buffer}, {ys.shape[-1]}) "
                         f"targets (Pairs.of(..., buffer={aid.buffer})), got {aid.pairs.inputs.shape} and "
                         f"{aid.pairs.targets.shape}")
    out = _run(model, method, adaptive, aid, prior, ys, us, mask, jnp.asarray(aid_epochs), save_every)
    checked(out.filter, "NN-aided adaptive filter", save_every)
    return out
