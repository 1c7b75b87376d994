"""Tuning filter parameters by gradient descent, and resumable parameter sweeps."""

from .parameters import alpha_from_raw, alpha_to_raw, cov_from_raw, cov_to_raw
from .sweep import sweep
from .tune import TuneResult, tune

__all__ = ["TuneResult", "alpha_from_raw", "alpha_to_raw", "cov_from_raw", "cov_to_raw", "sweep", "tune"]
