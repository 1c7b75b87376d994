"""Tuning filter parameters by gradient descent, resumable parameter sweeps, and the NN-aided
filters' network with its Levenberg-Marquardt fitting."""

from .network import Fit, Network, fit_network, least_squares
from .parameters import alpha_from_raw, alpha_to_raw, cov_from_raw, cov_to_raw
from .sweep import sweep
from .tune import TuneResult, tune
from .uncertainty import StandardErrors, standard_errors

__all__ = ["Fit", "Network", "StandardErrors", "fit_network", "least_squares",
           "TuneResult", "alpha_from_raw", "alpha_to_raw", "cov_from_raw", "cov_to_raw",
           "standard_errors", "sweep", "tune"]
