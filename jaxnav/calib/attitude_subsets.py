"""Choosing a calibration's attitudes as the report did (§4.5.2).

The report recorded 26 attitudes, tried "various combinations of attitudes and parameters" and
kept the one that "gave the smallest internal standard deviation in the adjustment for the gyro
biases and accelerometer biases, scale factors and non-orthogonality errors": the first 10
(its Scenario 3). :func:`select_attitudes` applies that rule to the first n attitudes in the
order they were recorded, n from ``smallest`` to all: per n the 9-parameter accelerometer and
the 3-parameter gyro fits, scored by the geometric mean over those 12 parameters of the
internal σ (:attr:`~jaxnav.calib.TriadCalibration.internal_sigma`) relative to the prior σ.

The internal σ is the formal σ scaled by the a-posteriori variance factor, itself estimated
from the n − 9 (or n − 3) residual degrees of freedom. With few attitudes that factor is a
noisy number, so the rule rewards the subsets whose residuals happen to be small: it chooses
a subset, it does not prove it better. Whether it is better is for the navigation to say
(:mod:`jaxnav.experiments.calibration` runs both).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from .multi_position import TriadCalibration, calibrate_triad


@dataclass(frozen=True)
class AttitudeChoice:
    """sizes (S,) the prefix lengths tried, scores (S,) their geometric-mean internal σ over
    prior σ, chosen: the prefix length with the smallest score, attitudes (chosen,) indices."""

    sizes: np.ndarray
    scores: np.ndarray
    chosen: int

    @property
    def attitudes(self) -> np.ndarray:
        return np.arange(self.chosen)


def score(accel: TriadCalibration, gyro: TriadCalibration, accel_prior, gyro_prior) -> float:
    """Geometric mean of internal σ / prior σ over the accelerometer fit's and the gyro bias
    fit's parameters (the report's criterion, made unit-free)."""
    ratio = np.concatenate([accel.internal_sigma / np.asarray(accel_prior)[:accel.sigma.size],
                            gyro.internal_sigma / np.asarray(gyro_prior)[:gyro.sigma.size]])
    return float(np.exp(np.mean(np.log(ratio))))


def select_attitudes(accel_means, accel_sigma, gyro_means, gyro_sigma, g: float, omega: float, accel_prior,
                     gyro_prior, smallest: int = 10) -> AttitudeChoice:
    """The report's rule (module docstring) over the first n of A recorded attitudes, n =
    ``smallest`` … A: means (A, 3) and σ (A,) of each triad (:func:`~jaxnav.calib.static_means`),
    the references g [m/s²] and ω_e [rad/s], the priors (9,) of MAP fits
    (:func:`~jaxnav.calib.grade_sigmas`)."""
    A = np.asarray(accel_means).shape[0]
    if not 10 <= smallest <= A:
        raise ValueError(f"smallest must be between 10 (9 accelerometer parameters and a residual) and {A}, got {smallest!r}")
    sizes = np.arange(smallest, A + 1)
    scores = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # each fit's own flags are not the question here
        for n in sizes:
            ca = calibrate_triad(accel_means, accel_sigma, g, "full", accel_prior, attitudes=np.arange(n))
            cg = calibrate_triad(gyro_means, gyro_sigma, omega, "bias", gyro_prior, attitudes=np.arange(n))
            scores.append(score(ca, cg, accel_prior, gyro_prior))
    scores = np.asarray(scores)
    return AttitudeChoice(sizes, scores, int(sizes[np.argmin(scores)]))
