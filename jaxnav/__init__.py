"""jaxnav: differentiable nonlinear filters and smoothers for IMU/GPS integration, in JAX.

Generic filters work in float32 or float64 (they follow the inputs' dtype). Navigation needs
float64: enable it with ``jax.config.update("jax_enable_x64", True)`` before creating arrays;
navigation models refuse to run without it. Importing jaxnav sets one XLA flag for the CPU
backend unless XLA_FLAGS already sets it (:mod:`jaxnav.core.xla_defaults`).

Inputs are validated before tracing, with errors naming the argument
(:mod:`jaxnav.core.inputs`); a run that goes non-finite inside raises
:class:`NonFiniteError` naming the first bad step (:mod:`jaxnav.core.health`).
"""

from .core.xla_defaults import cpu_compile_defaults

cpu_compile_defaults()  # before any of jaxnav's modules can start JAX's backend

from . import (  # noqa: E402
                               post,  # noqa: F401  (jaxnav.post: wave correlation filter, end-matching, Allan deviation)
                               process,  # noqa: F401  (jaxnav.process: your own logs in, a solution out)
)
from .core.gaussian import Gaussian
from .core.health import ImplausibleResultWarning, NonFiniteError, first_bad_step
from .core.iterated import Iterated
from .core.interval import Interval, IntervalInputs, MixedLinearInterval, interval, interval_data, interval_noise
from .core.linearization import Extended, Linearization, Unscented
from .core.mixed_linear import MixedLinearSSM
from .core.model import GaussianSSM, StateSpaceModel
from .core.prng import SPLITMIX64, splitmix_key
from .core.results import FilterResult, ParticleResult, SmootherResult
from .core.sigma_points import CubatureSigmaPoints, GaussHermiteSigmaPoints, ScaledSigmaPoints, SigmaPointRule
from .filters.adaptive import CovarianceMatching, SageHusa, ScaleMatching, adaptive_filter, aekf, aukf
from .filters.gaussian import ekf, gaussian_filter, ukf
from .filters.parallel import parallel_kalman_filter
from .filters.nn_adaptive import InnovationNetwork, nn_adaptive_filter
from .filters.particle import (
                               BootstrapProposal,
                               LocalUnscentedProposal,
                               UnscentedProposal,
                               aupf,
                               bootstrap_pf,
                               particle_filter,
                               upf,
)
from .filters.rbpf import RaoBlackwellProposal, rbpf, rbupf
from .filters.square_root import sqrt_filter
from .smoothers.adaptive import aeks, auks, nn_aeks, nn_auks
from .smoothers.iterated import IteratedSmootherResult, iterated_smoother
from .smoothers.parallel import parallel_iterated_smoother, parallel_rts
from .smoothers.particle import ffbs, lineage_mean, rbps, ups
from .smoothers.rts import gaussian_smoother, rts, urts
from .smoothers.two_filter import two_filter_smoother

__version__ = "0.1.0"

__all__ = [
    "BootstrapProposal",
    "LocalUnscentedProposal",
    "CovarianceMatching",
    "SageHusa",
    "ScaleMatching",
    "CubatureSigmaPoints",
    "Extended",
    "FilterResult",
    "Gaussian",
    "GaussHermiteSigmaPoints",
    "GaussianSSM",
    "InnovationNetwork",
    "Interval",
    "IntervalInputs",
    "Iterated",
    "IteratedSmootherResult",
    "Linearization",
    "MixedLinearInterval",
    "MixedLinearSSM",
    "ImplausibleResultWarning",
    "NonFiniteError",
    "ParticleResult",
    "RaoBlackwellProposal",
    "SPLITMIX64",
    "ScaledSigmaPoints",
    "SigmaPointRule",
    "SmootherResult",
    "StateSpaceModel",
    "Unscented",
    "UnscentedProposal",
    "adaptive_filter",
    "aeks",
    "aekf",
    "aukf",
    "auks",
    "aupf",
    "bootstrap_pf",
    "ekf",
    "ffbs",
    "first_bad_step",
    "gaussian_filter",
    "gaussian_smoother",
    "interval",
    "interval_data",
    "interval_noise",
    "iterated_smoother",
    "lineage_mean",
    "nn_adaptive_filter",
    "nn_aeks",
    "nn_auks",
    "parallel_iterated_smoother",
    "parallel_kalman_filter",
    "parallel_rts",
    "particle_filter",
    "rbpf",
    "rbps",
    "rbupf",
    "rts",
    "splitmix_key",
    "sqrt_filter",
    "two_filter_smoother",
    "ukf",
    "upf",
    "ups",
    "urts",
]
