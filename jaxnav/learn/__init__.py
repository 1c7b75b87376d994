"""Tuning filter parameters by gradient descent, resumable parameter sweeps, and the NN-aided
filters' network with its Levenberg-Marquardt fitting."""

from .minimize import Minimum, minimize
from .network import Fit, Network, fit_network, least_squares
from .parameters import alpha_from_raw, alpha_to_raw, cov_from_raw, cov_to_raw
from .sweep import sweep
from .tune import TuneResult, tune
from .uncertainty import StandardErrors, standard_errors

__all__ = ["Fit", "Minimum", "Network", "StandardErrors", "fit_network", "least_squares",
           "TuneResult", "alpha_from_raw", "alpha_to_raw", "cov_from_raw", "cov_to_raw",
           "minimize", "standard_errors", "sweep", "tune"]
