"""How the studies score a solution against the truth: position errors at epochs (pre-update,
the report's score) and NEES. The statistics that need no model (standard errors, paired
reductions, run-averaged summaries, per-section spreads, coast errors) are
:mod:`jaxnav.core.metrics`'s, re-exported here for the studies.

The functions that take a ``setup`` read its ``truth`` (a simulated trajectory), ``model``
(:class:`~jaxnav.nav.ins_model.InsModel`) and ``fix_index`` (the fix epochs) only, so any study
whose setup has those fields can use them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ..core.metrics import coast_scores, jackknife_se, paired_reduction, reductions, section_std, standard_error, summary  # noqa: F401 (re-exported for the studies)
from ..nav import earth
from ..nav.ins_model import pack
from ..nav.mechanization import NavState


def truth_state(setup, k, sensor=None) -> jax.Array:
    """The true INS state (22,) at IMU epoch k, with sensor errors ``sensor`` (12,) (zero
    by default)."""
    tr = setup.truth
    nav = NavState(tr.lat[k], tr.lon[k], tr.h[k], tr.v_ned[k], tr.q_nb[k])
    return pack(nav, jnp.zeros(12) if sensor is None else sensor)


def ned_errors(setup, means: jax.Array, epochs: jax.Array) -> jax.Array:
    """Position error (J, 3) [m], north/east/down, of state vectors means (J, 28) against the
    truth at the IMU epochs ``epochs`` (J,)."""
    tr, k = setup.truth, epochs
    return earth.ned_offset(tr.lat[k], tr.h[k], means[:, 0] - tr.lat[k], means[:, 1] - tr.lon[k], means[:, 2] - tr.h[k])


def position_errors(setup, means: jax.Array, epochs: jax.Array) -> jax.Array:
    """3-D distance [m] (J,) between the positions of means (J, 28) and the truth at ``epochs``."""
    return jnp.linalg.norm(ned_errors(setup, means, epochs), axis=-1)


def pre_update_errors(setup, result) -> jax.Array:
    """3-D distance [m] between the predicted (free-inertial) position and the truth at each fix."""
    return position_errors(setup, result.pred_mean, setup.fix_index)


def nees(setup, result, sensor) -> jax.Array:
    """Normalized estimation error squared (J,) of the filtered 21-state at each fix epoch, the
    true sensor errors being ``sensor`` (12,)."""
    def one(k, mean, cov):
        e = setup.model.local(mean, truth_state(setup, k, sensor))
        return e @ jnp.linalg.solve(cov, e)

    return jax.vmap(one)(setup.fix_index, result.mean, result.cov)
