"""Particle filters: one scan, the proposal passed in (report §2.2.2-2.2.3).

Each step moves every particle with the proposal, multiplies its weight by the incremental
weight p(y | x) p(x | x_prev) / q(x | x_prev, y), records the weighted moments, the effective
sample size and log Σ w_prev·increment (the particle estimate of log p(y_k | y_1..y_{k-1})),
and resamples when the ESS falls below ``ess_threshold`` · N. Weights stay in the log domain.

Gradients. Particles are moved by reparameterized draws, so derivatives flow along each path;
resampling indices are discrete and carry none. With ``resampling_gradient='score'`` (the
default) each resampled particle's weight is reset to 1/N · wₐ/⊥(wₐ) (⊥: stop-gradient; Ścibior
& Wood 2021): the forward pass is unchanged (the ratio is exactly 1) but the gradient gains the
score term of the resampling step, ∇log wₐ. Then Ẑ·∇log Ẑ is an unbiased estimate of ∇p(y)
for any resampling scheme whose offspring counts have mean N·w (the estimate is linear in the
counts), and ∇log Ẑ a consistent one of ∇log p(y). ``'none'`` drops that term (uniform
weights after resampling, the usual practice): cheaper to reason about, but biased wherever
resampling happens (both are tested against the Kalman filter's exact gradient).

- :class:`BootstrapProposal`: q = the transition; the increment is the likelihood.
- :class:`UnscentedProposal` (the UPF of van der Merwe et al. 2000): every particle carries
  its own covariance; at a measurement step its UKF step (sigma points from the particle)
  gives q = N(m_i⁺, P_i⁺), from which the particle is drawn. Steps with nothing observed
  sample the transition (increment 1) and propagate the particle covariances by the UKF
  prediction, so an IMU-rate model with sparse fixes pays for the update only at fixes.
- :class:`LocalUnscentedProposal` (``upf(..., covariance='transition')``): each particle's UKF
  step starts from the particle itself, N(f(xᵢ), Q), so q approximates the optimal proposal
  p(x_k | x_{k-1}^i, y_k) (Doucet, Godsill & Andrieu 2000; exact for a linear-Gaussian model,
  whose increment is then p(y_k | x_{k-1}^i)). No covariance is carried: the weights stay spread
  where the process noise is small against the filter's uncertainty, which makes the UPF's
  collapse, and only the measurement is pushed through sigma points.

Adding a proposal means writing its ``init`` and ``propose`` (and ``moments`` when a particle
is more than a point, as in :mod:`jaxnav.filters.rbpf`); the scan, weighting and resampling
are shared.
"""

from __future__ import annotations

import abc
from typing import Any, Callable

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ..core import resampling
from ..core.gaussian import Gaussian
from ..core.health import checked, warn_if_implausible
from ..core.inputs import check_key, check_save_every, check_sequence, in_range, positive_int
from ..core.linalg import cholesky
from ..core.prng import stream_key
from ..core.held import BlockUnscented
from ..core.interval import Interval
from ..core.linearization import Unscented
from ..core.model import StateSpaceModel, gaussian_log_pdf
from ..core.results import ParticleResult, ParticleStep
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.update import condition
from . import adaptive as adaptive_layer  # the layer's state and estimates; aupf lives here, beside upf
from .saving import scan_saving

from ..core.types import Array, Key, Mask, Measurements


def sample_prior(model: StateSpaceModel, prior: Gaussian, key: Array, n: int) -> Array:
    """n draws (n, nx) of prior.mean ⊕ N(0, prior.cov)."""
    L = cholesky(prior.cov)
    eps = jax.random.normal(key, (n, L.shape[-1]), L.dtype)
    return jax.vmap(lambda e: model.retract(prior.mean, L @ e))(eps)


def _noise(model: StateSpaceModel, X: Array, key: Array, dtype=None) -> Array:
    """Standard normal draws (N, n) for N particles X (N, nx), in one call, drawn in ``dtype``
    (None: X's) and returned in X's dtype."""
    shape = (X.shape[0], model.tangent_dim(X[0]))
    return jax.random.normal(key, shape, X.dtype if dtype is None else dtype).astype(X.dtype)


class Proposal(eqx.Module):
    # Whether the importance weight evaluates the transition density, which needs a
    # non-singular process noise (checked at the prior before a run).
    weighs_transition = False

    @abc.abstractmethod
    def init(self, model: StateSpaceModel, prior: Gaussian, key: Array, n: int) -> Any:
        """Initial particles: a pytree with leading axis n."""

    @abc.abstractmethod
    def states(self, particles: Any) -> Array:
        """The particles' states (n, nx)."""

    @abc.abstractmethod
    def propose(self, model, particles, u, y, observed, key) -> tuple[Any, Array]:
        """(moved particles, log incremental weights (n,))."""

    def moments(self, model, particles, log_w) -> tuple[Array, Array]:
        """Weighted mean (nx,) and covariance (k, k) of the filtered cloud."""
        return weighted_moments(model, self.states(particles), log_w)


class PointProposal(Proposal):
    """A proposal whose particles are bare states (n, nx), drawn first from the prior."""

    def init(self, model, prior, key, n):
        return sample_prior(model, prior, key, n)

    def states(self, particles):
        return particles


class BootstrapProposal(PointProposal):
    """q = the transition. noise_dtype: the precision the transition noise is drawn in (None:
    the particles'); see :func:`bootstrap_pf`."""

    noise_dtype: Any = eqx.field(static=True, default=None)

    def propose(self, model, particles, u, y, observed, key):
        eps = _noise(model, particles, key, self.noise_dtype)
        x = jax.vmap(model.transition_from_noise, (0, None, 0))(particles, u, eps)
        log_lik = lax.cond(
            jnp.any(observed),
            lambda x: jax.vmap(model.observation_log_prob, (None, 0, None, None))(y, x, u, observed),
            lambda x: jnp.zeros(x.shape[0], x.dtype),
            x,
        )
        return x, log_lik


def _draw_from_update(model, method, x, m_pred, P_pred, u, y, observed, e, exact: bool = True):
    """One particle's unscented proposal: the UKF update N(m_f, P_f) of the predicted N(m_pred,
    P_pred), a draw x_new = m_f ⊕ chol(P_f) e from it, and the log incremental weight
    log p(y | x_new) + log p(x_new | x) − log q(x_new) (``exact``), or log p(y | x_new) only (the
    report's likelihood weight, see :class:`UnscentedProposal`)."""
    y_hat, S, C, _ = method.measure(model, m_pred, P_pred, u)
    m_f, P_f, _, _ = condition(model, m_pred, P_pred, y, observed, y_hat, S, C)
    x_new = model.retract(m_f, cholesky(P_f) @ e)
    log_w = model.observation_log_prob(y, x_new, u, observed)
    if exact:
        log_w = log_w + model.transition_log_prob(x_new, x, u) - gaussian_log_pdf(model.local(m_f, x_new), P_f)
    return x_new, P_f, log_w


WEIGHTS = ("importance", "likelihood")


class UnscentedCloud(eqx.Module):
    """A cloud of particles that carry their own UKF covariance: x (N, nx), P (N, n, n)
    (leading axes (T, N) when a filter stores clouds)."""

    x: Array
    P: Array


class UnscentedProposal(Proposal):
    """Particles are an :class:`UnscentedCloud`; P starts at the prior covariance. rule: the
    per-particle UKF's sigma points; noise_dtype: the precision of the draws (see
    :func:`bootstrap_pf`).

    weight: 'importance' (default; van der Merwe et al. 2000), p(y|x') p(x'|x) / q(x'), which
    uses the model's transition density, so the process noise must be non-singular in the
    tangent space (a zero-variance state direction has no density); or 'likelihood', p(y|x')
    alone, as the report describes its UPF. The likelihood weight is not an importance weight:
    q already conditions on y, so y counts twice and the cloud and the likelihood estimate
    are biased (measured in tests/test_particle.py), whatever N.

    block: on an :func:`~jaxnav.interval` model, each particle's UKF predicts with
    :class:`~jaxnav.core.held.BlockUnscented` (sigma points through the block's combined step,
    the particle's mean through every step): about K× fewer transitions for K steps per block.
    sub: with ``block``, combine every ``sub`` steps instead (dividing K): K/sub transitions
    per point, each combined step short (at long fix intervals one combined step is too
    coarse: ``benchmarks/upf_block_gaps.py``). Only the proposal changes; the importance
    weight still uses the model's exact K-step transition density."""

    rule: SigmaPointRule = ScaledSigmaPoints()
    noise_dtype: Any = eqx.field(static=True, default=None)
    weight: str = eqx.field(static=True, default="importance")
    block: bool = eqx.field(static=True, default=False)
    # A field of its own, not an int in `block`: 1 == True would share a compiled program.
    sub: int | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if self.weight not in WEIGHTS:
            raise ValueError(f"weight must be one of {WEIGHTS}, got {self.weight!r}")

    @property
    def method(self) -> Unscented:
        return BlockUnscented(self.rule, sub=self.sub) if self.block else Unscented(self.rule)

    @property
    def weighs_transition(self):
        return self.weight == "importance"

    def init(self, model, prior, key, n):
        x = sample_prior(model, prior, key, n)
        return UnscentedCloud(x, jnp.broadcast_to(prior.cov, (n,) + prior.cov.shape))

    def states(self, particles):
        return particles.x

    def propose(self, model, particles, u, y, observed, key):
        method = self.method
        eps = _noise(model, particles.x, key, self.noise_dtype)

        def predict(x, P):
            return method.predict(model, x, P, u)[:2]

        def refine(x, P, e):
            x_new, P_f, log_w = _draw_from_update(model, method, x, *predict(x, P), u, y, observed, e,
                                                  self.weight == "importance")
            return UnscentedCloud(x_new, P_f), log_w

        def drift(x, P, e):
            return UnscentedCloud(model.transition_from_noise(x, u, e), predict(x, P)[1]), jnp.zeros((), P.dtype)

        return lax.cond(jnp.any(observed), jax.vmap(refine), jax.vmap(drift), particles.x, particles.P, eps)


class LocalUnscentedProposal(PointProposal):
    """At a measurement step each particle is drawn from the UKF update of N(f(xᵢ), Q(xᵢ)), the
    transition from the particle itself (see the module doc). The weight uses the transition
    density, so the process noise must be non-singular. rule and noise_dtype as for
    :class:`UnscentedProposal`."""

    weighs_transition = True
    rule: SigmaPointRule = ScaledSigmaPoints()
    noise_dtype: Any = eqx.field(static=True, default=None)

    def propose(self, model, particles, u, y, observed, key):
        method = Unscented(self.rule)
        eps = _noise(model, particles, key, self.noise_dtype)

        def refine(x, e):
            x_new, _, log_w = _draw_from_update(model, method, x, model.transition(x, u), model.transition_cov(x, u),
                                                u, y, observed, e)
            return x_new, log_w

        def drift(x, e):
            return model.transition_from_noise(x, u, e), jnp.zeros((), x.dtype)

        return lax.cond(jnp.any(observed), jax.vmap(refine), jax.vmap(drift), particles, eps)


def weighted_moments(model: StateSpaceModel, X: Array, log_w: Array) -> tuple[Array, Array]:
    """Weighted mean (nx,) and tangent-space covariance (k, k) of particles X (n, nx) with
    normalized log-weights (n,). Manifold states average their tangent vectors at the
    heaviest particle, then take deviations at that mean."""
    w = jnp.exp(log_w)
    if model.euclidean:
        m = w @ X
    else:
        ref = X[jnp.argmax(log_w)]
        m = model.retract(ref, w @ jax.vmap(model.local, (None, 0))(ref, X))
    D = jax.vmap(model.local, (None, 0))(m, X)
    return m, (D * w[:, None]).T @ D


def _adapt(adaptive, model, a, mean, P, u, y, observed):
    """The adaptive layer's step from the cloud's Gaussian shadow: the previous filtered cloud's
    weighted mean with the shadow's own covariance P, pushed through one unscented prediction
    (and measurement, where something is observed). The covariance follows the Kalman
    recursion rather than the cloud's spread, which sample impoverishment shrinks (with it the
    gain, and Q̂ = K Ĉ Kᵀ could not grow back from a too small Q). Returns the new layer state
    and the shadow's covariance after the step."""
    shadow = Unscented()
    base = getattr(model, "model", model)  # the model's own noise: R̂'s floor, the scales' unit
    m_pred, P_pred, C_pred = shadow.predict(model, mean, P, u)

    def enter(a):
        _, P_f, v, S, C, R, _ = adaptive_layer.measurement_update(model, shadow, m_pred, P_pred, u, y, observed)
        return adaptive.update(a, adaptive_layer.innovation(base, v, observed, S, C, R, m_pred, P_pred, u)), P_f

    a = adaptive.predicted(a, P, C_pred, base.transition_cov(mean, u))
    return lax.cond(jnp.any(observed), enter, lambda a: (a, P_pred), a)


@eqx.filter_jit
def _run(model, proposal, prior, ys, us, mask, key, num_particles: int, resample: Callable,
         ess_threshold, save_every: int, keep: bool = False, score: bool = True, adaptive=None) -> ParticleResult:
    n = num_particles
    k_init, k_run = jax.random.split(stream_key(key))  # SplitMix64: a tenth of threefry's cost per bit
    log_uniform = -jnp.log(jnp.asarray(n, prior.mean.dtype))
    identity = jnp.arange(n, dtype=jnp.int32)
    base = model

    def step(carry, inputs):
        particles, log_w, key, anc, i, adapted = carry
        u, y, observed = inputs
        model = base if adapted is None else adaptive_layer.AdaptedNoise(base, adapted[0])
        key, k_prop, k_res = jax.random.split(key, 3)
        particles, log_inc = proposal.propose(model, particles, u, y, observed, k_prop)
        log_w, ll = resampling.normalize(log_w + log_inc)
        ll = jnp.where(jnp.any(observed), ll, 0.0)  # exactly 0, not a rounding of log Σ w
        e = jnp.where(jnp.isfinite(ll), resampling.ess(log_w), 0.0)
        mean, cov = proposal.moments(model, particles, log_w)
        noise = (None, None)
        if adapted is not None:
            a, P_shadow = _adapt(adaptive, model, *adapted, u, y, observed)
            adapted = (a, mean, P_shadow)
            noise = adaptive_layer.in_force(adaptive_layer.AdaptedNoise(base, a), mean, u)
        do = e < ess_threshold * n
        cloud = (particles, log_w, anc) if keep else (None, None, None)

        def resampled(particles, log_w):
            idx = resample(k_res, log_w)
            new_w = jnp.full_like(log_w, log_uniform)
            if score:  # value log_uniform exactly; gradient ∇log w_a (see the module doc)
                new_w = new_w + (log_w[idx] - lax.stop_gradient(log_w[idx]))
            return jax.tree_util.tree_map(lambda a: a[idx], particles), new_w, idx

        # Only resample (and gather the cloud) at the steps that need it.
        particles, log_w, idx = lax.cond(do, resampled, lambda p, w: (p, w, identity), particles, log_w)
        if keep:  # anc: each particle's ancestor in the last stored cloud (composed over unstored steps)
            anc = jnp.where((i + 1) % save_every == 0, idx, anc[idx])
        return (particles, log_w, key, anc, i + 1, adapted), ParticleStep(mean, cov, e, do, *cloud, ll, *noise)

    adapted = None
    if adaptive is not None:
        adapted = (adaptive.init(prior.cov.shape[-1], ys.shape[-1], prior.cov.dtype), prior.mean, prior.cov)
    carry = (proposal.init(model, prior, k_init, n), jnp.full((n,), log_uniform), k_run, identity, jnp.int32(0),
             adapted)
    _, o = scan_saving(step, carry, (us, ys, mask), save_every)
    return ParticleResult(o.mean, o.cov, o.ess, o.resampled, o.log_likelihood, o.log_likelihood.sum(),
                          o.particles, o.log_weights, o.ancestors, o.Q, o.R, save_every)


def particle_filter(
    model: StateSpaceModel,
    prior: Gaussian,
    ys: Measurements,
    *,
    key: Key,
    num_particles: int,
    proposal: Proposal,
    us: Any = None,
    mask: Mask | None = None,
    resampling_scheme: str | Callable = "systematic",
    ess_threshold: float = 0.5,
    save_every: int = 1,
    keep_particles: bool = False,
    resampling_gradient: str = "score",
    adaptive: adaptive_layer.Adaptation | None = None,
) -> ParticleResult:
    """Particle filter with the given proposal (what :func:`bootstrap_pf`, :func:`upf`,
    :func:`aupf` and :func:`~jaxnav.rbpf` call).

    Args:
        model: the state-space model.
        prior: belief about x_0.
        ys: (T, m) measurements.
        key: a PRNG key.
        num_particles: N (static).
        proposal: a :class:`Proposal` (bootstrap, unscented, Rao-Blackwellized or your own).
        us, mask, resampling_scheme, ess_threshold: as for :func:`bootstrap_pf`.
        save_every, keep_particles, resampling_gradient: as for :func:`bootstrap_pf`.
        adaptive: None, or an adaptation method (:class:`~jaxnav.ScaleMatching`, ... ; see
            :func:`aupf`; not for Rao-Blackwellized proposals).

    Returns:
        A :class:`~jaxnav.ParticleResult`.
    """
    if resampling_gradient not in ("score", "none"):
        raise ValueError(f"resampling_gradient must be 'score' or 'none', got {resampling_gradient!r}")
    prior, ys, us, mask = check_sequence(model, prior, ys, us, mask,
                                         definite_q=proposal.weighs_transition)
    if adaptive is not None:
        adaptive = adaptive_layer.check(adaptive, prior.cov.shape[-1], ys.shape[-1], mask)
        if not isinstance(proposal, (PointProposal, UnscentedProposal)):
            raise ValueError(f"adaptive needs a bootstrap or unscented proposal, got {type(proposal).__name__}")
        if proposal.weighs_transition and adaptive.keeps_q_definite() is False:
            raise ValueError("an adaptive unscented particle filter needs q_floor > 0 in every tangent component: "
                             "its weights use the transition density, which K Ĉ Kᵀ (rank ≤ m) alone does not have")
    num_particles = positive_int("num_particles", num_particles)
    in_range("ess_threshold", ess_threshold, 0.0, 1.0)
    save_every = check_save_every(save_every, ys.shape[0])
    check_key(key)
    if getattr(proposal, "rule", None) is not None:  # an unscented proposal (the RBPF's may have none)
        Unscented(proposal.rule).check(prior.cov.shape[-1])
    if isinstance(resampling_scheme, str):
        if resampling_scheme not in resampling.SCHEMES:
            raise ValueError(f"resampling_scheme must be one of {sorted(resampling.SCHEMES)} or a function, "
                             f"got {resampling_scheme!r}")
        resampling_scheme = resampling.SCHEMES[resampling_scheme]
    noise_dtype = getattr(proposal, "noise_dtype", None)
    if noise_dtype is not None and not jnp.issubdtype(noise_dtype, jnp.floating):
        raise ValueError(f"noise_dtype must be a floating dtype (e.g. jnp.float32) or None, got {noise_dtype!r}")
    out = _run(model, proposal, prior, ys, us, mask, key, num_particles, resampling_scheme,
               jnp.asarray(ess_threshold, prior.mean.dtype), save_every, bool(keep_particles),
               resampling_gradient == "score", adaptive)
    name = type(proposal).__name__ + " particle filter"
    cause = ("the adapted Q is probably too small for the particles to reach the data (covariance matching's "
             "Q̂ = K Ĉ Kᵀ gives the states the fixes do not observe almost no noise): raise adaptive.q_floor, adapt "
             "only where the model has noise (q_mask), or use jaxnav.ScaleMatching") if isinstance(
        adaptive, adaptive_layer.CovarianceMatching) else (
        "the particles do not reach the data: Q or R far too small for these data, or a proposal too narrow")
    return warn_if_implausible(checked(out, name, save_every), name, ys.shape[-1], cause)


def bootstrap_pf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, key: Key, num_particles: int,
                 us: Any = None, mask: Mask | None = None, resampling_scheme: str | Callable = "systematic",
                 ess_threshold: float = 0.5, save_every: int = 1, keep_particles: bool = False,
                 resampling_gradient: str = "score", noise_dtype=jnp.float32) -> ParticleResult:
    """Bootstrap particle filter (sequential importance resampling, report §2.2.2).

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`; it is sampled through
            ``transition_from_noise`` and weighted by ``observation_log_prob`` (Gaussian by
            default; override either for other noise).
        prior: belief about x_0.
        ys: (T, m) measurements.
        key: a PRNG key.
        num_particles: N (static).
        us: controls, as for :func:`~jaxnav.ekf`.
        mask: as for :func:`~jaxnav.ekf`.
        resampling_scheme: 'systematic' (default), 'stratified', 'residual', 'multinomial',
            or a function (key, log_weights (N,)) -> indices (N,).
        ess_threshold: resample when ESS < ess_threshold · N (0: never; 1: whenever the
            weights are unequal).
        save_every: store every save_every-th step only (as for the Gaussian filters).
        keep_particles: also return the stored steps' clouds (before resampling),
            log-weights and ancestors, which the particle smoothers need (memory: stored
            steps × N × particle).
        resampling_gradient: 'score' (default) or 'none', how derivatives pass a resampling
            step (see the module docstring); the forward pass is the same.
        noise_dtype: the precision of the standard-normal draws that move the particles
            (default ``jnp.float32``; None: the prior's dtype). float32 halves the random bits
            and makes the inverse-CDF transform about 4× cheaper on a CPU, where at 10⁵
            particles the draws are most of a step; 24-bit draws are far below any particle
            filter's Monte Carlo error (the unbiasedness and convergence tests run with it).
            The bits come from SplitMix64 seeded by ``key``
            (:func:`~jaxnav.core.prng.stream_key`), 4-5× cheaper than threefry's.

    Returns:
        A :class:`~jaxnav.ParticleResult`. Jitted; composes with ``vmap`` over keys.
    """
    return particle_filter(model, prior, ys, key=key, num_particles=num_particles,
                           proposal=BootstrapProposal(noise_dtype), us=us, mask=mask,
                           resampling_scheme=resampling_scheme, ess_threshold=ess_threshold, save_every=save_every,
                           keep_particles=keep_particles, resampling_gradient=resampling_gradient)


def block_fields(model: StateSpaceModel, block: bool | int) -> tuple[bool, int | None]:
    """:class:`UnscentedProposal`'s (block, sub) for ``upf``'s or ``ups``'s ``block`` argument,
    checked against the model (the block proposals need an :func:`~jaxnav.interval` model)."""
    if not (isinstance(block, bool) or isinstance(block, int) and block >= 1):
        raise ValueError(f"block must be False, True or a positive number of steps, got {block!r}")
    if block is not False and not isinstance(model, Interval):
        raise ValueError(f"block={block!r} needs a jaxnav.interval(model) (blocks of steps), got {type(model).__name__}")
    return block is not False, None if isinstance(block, bool) else block


def upf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, key: Key, num_particles: int,
        us: Any = None, mask: Mask | None = None, sigma_points: SigmaPointRule | None = None,
        resampling_scheme: str | Callable = "systematic", ess_threshold: float = 0.5,
        save_every: int = 1, keep_particles: bool = False, resampling_gradient: str = "score",
        noise_dtype=None, covariance: str = "particle",
        adaptive: adaptive_layer.Adaptation | None = None, weight: str = "importance",
        block: bool | int = False) -> ParticleResult:
    """Unscented particle filter (report §2.2.3): a UKF step per particle as its proposal.

    The model's process noise must be non-singular (see :class:`UnscentedProposal`). For an
    IMU-rate model with sparse fixes run it on ``jaxnav.interval(model)`` (one step per fix).
    The Rao-Blackwellized filters suit constant unknowns better than either covariance choice.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        key: a PRNG key.
        num_particles: N (static).
        us: controls, as for :func:`~jaxnav.ekf`.
        mask: as for :func:`~jaxnav.ekf`.
        sigma_points: the rule of the per-particle UKF (default ``ScaledSigmaPoints()``).
        resampling_scheme, ess_threshold, save_every, keep_particles, resampling_gradient:
            as for :func:`bootstrap_pf`.
        noise_dtype: the precision of the particle draws from each UKF's q (as for
            :func:`bootstrap_pf`).
        covariance: 'particle' (default; van der Merwe's UPF, the report's): each particle
            carries its own UKF covariance (an :class:`UnscentedCloud`). Where that is much
            broader than the transition noise (slowly drifting sensor errors, integrated
            noise) the weight p(x'|x)/q(x') picks one particle per step. 'transition': each
            particle's UKF step starts from the particle with only the process noise
            (:class:`LocalUnscentedProposal`), whose weights stay spread there and which
            pushes only the measurement through sigma points; :func:`~jaxnav.ups` needs
            'particle'.
        adaptive: None, or covariance-matching settings (see :func:`aupf`).
        weight: 'importance' (default, exact) or 'likelihood' (the report's: p(y|x) alone, not
            an importance weight, biased; see :class:`UnscentedProposal`; with
            ``covariance='particle'`` only).
        block: on an :func:`~jaxnav.interval` model, the particles' UKFs push their sigma
            points through each block's combined step rather than its K steps (True), or
            through combined steps of ``block`` steps each (an integer dividing K; see
            :class:`UnscentedProposal`; with ``covariance='particle'`` only).

    Returns:
        A :class:`~jaxnav.ParticleResult`.
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    if covariance not in ("particle", "transition"):
        raise ValueError(f"covariance must be 'particle' or 'transition', got {covariance!r}")
    for name, v, default in (("weight", weight, "importance"), ("block", block, False)):
        if v != default and covariance != "particle":
            raise ValueError(f"{name}={v!r} is offered with covariance='particle' only (the report's UPF)")
    on, sub = block_fields(model, block)
    proposal = (UnscentedProposal(rule, noise_dtype, weight, on, sub) if covariance == "particle"
                else LocalUnscentedProposal(rule, noise_dtype))
    return particle_filter(model, prior, ys, key=key, num_particles=num_particles, proposal=proposal, us=us,
                           mask=mask, resampling_scheme=resampling_scheme, ess_threshold=ess_threshold,
                           save_every=save_every, keep_particles=keep_particles,
                           resampling_gradient=resampling_gradient, adaptive=adaptive)


def aupf(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, key: Key, num_particles: int,
         adaptive: adaptive_layer.Adaptation = adaptive_layer.ScaleMatching(), us: Any = None, mask: Mask | None = None,
         sigma_points: SigmaPointRule | None = None, resampling_scheme: str | Callable = "systematic",
         ess_threshold: float = 0.5, save_every: int = 1, keep_particles: bool = False,
         resampling_gradient: str = "score", noise_dtype=None, covariance: str = "particle",
         block: bool | int = False, weight: str = "importance") -> ParticleResult:
    """Adaptive unscented particle filter (AUPF, report §2.3): :func:`upf` whose Q and/or R adapt
    to the innovations of the cloud's Gaussian shadow (see :mod:`jaxnav.filters.adaptive`).
    The particles' UKFs and the weights use the adapted noise once the window fills; with the
    report's ``CovarianceMatching``, ``adaptive.q_floor`` must be positive.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel` (an :func:`~jaxnav.interval` model for an
            IMU-rate model with sparse fixes).
        prior: belief about x_0.
        ys: (T, m) measurements.
        key: a PRNG key.
        num_particles: N (static).
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching` on Q).
        us, mask, sigma_points, resampling_scheme, ess_threshold, save_every: as for :func:`upf`.
        keep_particles, resampling_gradient, noise_dtype, covariance, block: as for
            :func:`upf`; the block proposals add the adapted Q over the interval, as the
            per-step one does.
        weight: as for :func:`upf` ('likelihood': the report's AUPF, weighted by p(y|x) alone).

    Returns:
        A :class:`~jaxnav.ParticleResult` with ``Q`` and ``R`` in force after each stored step.
    """
    return upf(model, prior, ys, key=key, num_particles=num_particles, us=us, mask=mask, sigma_points=sigma_points,
               resampling_scheme=resampling_scheme, ess_threshold=ess_threshold, save_every=save_every,
               keep_particles=keep_particles, resampling_gradient=resampling_gradient, noise_dtype=noise_dtype,
               covariance=covariance, adaptive=adaptive, block=block, weight=weight)
