"""The adaptive smoothers: an adaptive filter (:mod:`jaxnav.filters.adaptive`, or the NN-aided
one of :mod:`jaxnav.filters.nn_adaptive`), then the RTS or unscented RTS smoother on its
predictions, which carry each step's adapted Q (report §2.3: AEKS, AUKS, NN-AEKS, NN-AUKS)."""

from __future__ import annotations

from typing import Any

from ..core.gaussian import Gaussian
from ..core.linearization import Extended, Unscented
from ..core.model import StateSpaceModel
from ..core.results import FilterResult, SmootherResult
from ..core.sigma_points import ScaledSigmaPoints, SigmaPointRule
from ..core.types import Mask, Measurements
from ..filters.adaptive import Adaptation, ScaleMatching, aekf, aukf
from ..filters.nn_adaptive import InnovationNetwork, NNAidedResult, nn_adaptive_filter
from .rts import gaussian_smoother


def _smoothed(model, prior, result: FilterResult, method, us, save_every) -> tuple[FilterResult, SmootherResult]:
    return result, gaussian_smoother(model, prior, result, method=method, us=us, save_every=save_every)


def aeks(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *,
         adaptive: Adaptation = ScaleMatching(), us: Any = None, mask: Mask | None = None,
         save_every: int = 1) -> tuple[FilterResult, SmootherResult]:
    """Adaptive extended Kalman smoother (AEKS): :func:`~jaxnav.aekf`, then the RTS smoother on its
    predictions, which carry each step's adapted Q.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching`).
        us, mask, save_every: as for :func:`~jaxnav.ekf` (fixes at block ends for save_every > 1).

    Returns:
        (the :class:`~jaxnav.FilterResult`, the :class:`~jaxnav.SmootherResult`).
    """
    result = aekf(model, prior, ys, adaptive=adaptive, us=us, mask=mask, save_every=save_every)
    return _smoothed(model, prior, result, Extended(), us, save_every)


def auks(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *,
         adaptive: Adaptation = ScaleMatching(), us: Any = None, mask: Mask | None = None,
         sigma_points: SigmaPointRule | None = None, save_every: int = 1) -> tuple[FilterResult, SmootherResult]:
    """Adaptive unscented Kalman smoother (AUKS): :func:`~jaxnav.aukf`, then the unscented RTS smoother
    on its predictions.

    Args:
        model: a :class:`~jaxnav.StateSpaceModel`.
        prior: belief about x_0.
        ys: (T, m) measurements.
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching`).
        us, mask, save_every: as for :func:`aeks`.
        sigma_points: as for :func:`~jaxnav.ukf`.

    Returns:
        (the :class:`~jaxnav.FilterResult`, the :class:`~jaxnav.SmootherResult`).
    """
    rule = ScaledSigmaPoints() if sigma_points is None else sigma_points
    result = aukf(model, prior, ys, adaptive=adaptive, us=us, mask=mask, sigma_points=rule, save_every=save_every)
    return _smoothed(model, prior, result, Unscented(rule), us, save_every)


def nn_aeks(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, aid: InnovationNetwork, aid_epochs: Mask,
            adaptive: Adaptation = ScaleMatching(), us: Any = None, mask: Mask | None = None,
            save_every: int = 1) -> tuple[NNAidedResult, SmootherResult]:
    """NN-aided adaptive extended Kalman smoother (report §2.3.1): :func:`~jaxnav.nn_adaptive_filter`
    with EKF moments, then the RTS smoother on its predictions (each step's adapted Q).

    Args:
        model: the state-space model.
        prior: belief about x_0.
        ys: (T, m) measurements.
        aid: the :class:`~jaxnav.InnovationNetwork`.
        aid_epochs: (T,) bool, see :func:`~jaxnav.nn_adaptive_filter`.
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching`).
        us, mask, save_every: as for :func:`~jaxnav.ekf`.

    Returns:
        (the :class:`~jaxnav.filters.nn_adaptive.NNAidedResult`, the :class:`~jaxnav.SmootherResult`).
    """
    res = nn_adaptive_filter(model, prior, ys, method=Extended(), aid=aid, aid_epochs=aid_epochs, adaptive=adaptive,
                             us=us, mask=mask, save_every=save_every)
    return res, gaussian_smoother(model, prior, res.filter, method=Extended(), us=us, save_every=save_every)


def nn_auks(model: StateSpaceModel, prior: Gaussian, ys: Measurements, *, aid: InnovationNetwork, aid_epochs: Mask,
            adaptive: Adaptation = ScaleMatching(), us: Any = None, mask: Mask | None = None,
            sigma_points: SigmaPointRule | None = None, save_every: int = 1) -> tuple[NNAidedResult, SmootherResult]:
    """NN-aided adaptive unscented Kalman smoother (report §2.3.1): :func:`~jaxnav.nn_adaptive_filter`
    with unscented moments, then the unscented RTS smoother on its predictions.

    Args:
        model: the state-space model.
        prior: belief about x_0.
        ys: (T, m) measurements.
        aid: the :class:`~jaxnav.InnovationNetwork`.
        aid_epochs: (T,) bool, see :func:`~jaxnav.nn_adaptive_filter`.
        adaptive: the adaptation method (default :class:`~jaxnav.ScaleMatching`).
        us, mask, save_every: as for :func:`~jaxnav.ekf`.
        sigma_points: as for :func:`~jaxnav.ukf`.

    Returns:
        (the :class:`~jaxnav.filters.nn_adaptive.NNAidedResult`, the :class:`~jaxnav.SmootherResult`).
    """
    method = Unscented(ScaledSigmaPoints() if sigma_points is None else sigma_points)
    res = nn_adaptive_filter(model, prior, ys, method=method, aid=aid, aid_epochs=aid_epochs, adaptive=adaptive,
                             us=us, mask=mask, save_every=save_every)
    return res, gaussian_smoother(model, prior, res.filter, method=method, us=us, save_every=save_every)
