"""The 19-state hand-held model and the hand-held experiment (report §4.3)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.experiments import handheld as H
from jaxnav.experiments.metrics import section_std
from jaxnav.nav.handheld_model import SPLITS
from jaxnav.nav.ins_model import ins_inputs


@pytest.fixture(scope="module")
def setup():
    return H.Setup(H.HandheldConfig(scenario="swing", rates=(1.0,), rbps_particles=20, methods=("EKS",)))


def test_setups_travel_to_worker_processes_as_their_configuration(setup):
    """A worker unpickles the setup with each batch of runs; equal to the first (by its
    configuration), it finds the program compiled for that one."""
    import pickle

    run = H._Smoothed(setup, "EKS")
    again = pickle.loads(pickle.dumps(run))
    assert again == run and hash(again) == hash(run)
    assert H._Smoothed(setup, "UPS") != run


def _state(setup, split, k):
    order = np.asarray(setup.models[split].dynamics.order)
    return jnp.concatenate([setup.x_true[k], jnp.zeros(12)])[order]


@pytest.mark.parametrize("split", sorted(SPLITS))
def test_error_free_increments_reproduce_the_truth(setup, split):
    """The model's step on the truth's own increments stays on the truth (mechanization and
    scenario generator agree), in either state order."""
    model = setup.models[split]
    us = ins_inputs(setup.imu.dv, setup.imu.dtheta, setup.imu.dt, jnp.zeros((setup.T, 3)))
    _, xs = jax.lax.scan(lambda x, u: (model.transition(x, u),) * 2, _state(setup, split, 0), us)
    pos_err = np.abs(np.asarray(model.position(xs) - setup.x_true[1:, :2])).max()
    assert pos_err < 1e-4, pos_err  # metres, over the 14 s swing


@pytest.mark.parametrize("split", sorted(SPLITS))
def test_split_is_the_first_order_expansion_in_the_linear_part(setup, split):
    model = setup.models[split]
    g = setup.grade
    rng = np.random.default_rng(0)
    s = np.concatenate([g.accel_bias * rng.normal(size=3), g.accel_sf * rng.normal(size=3),
                        g.gyro_bias * rng.normal(size=3), g.gyro_sf * rng.normal(size=3)])
    us = ins_inputs(setup.imu.dv, setup.imu.dtheta, setup.imu.dt, jnp.zeros((setup.T, 3)))
    u = jax.tree_util.tree_map(lambda a: a[300], us)
    c = jnp.concatenate([setup.x_true[300], jnp.asarray(s)])
    x = c[np.asarray(model.dynamics.order)]
    dn, xl = model.dn, x[model.dn:]
    exact = model.transition(x, u)
    fn, An, fl, Al = model.parts(x[:dn], u)
    split_form = jnp.concatenate([fn + An @ xl, fl + Al @ xl])
    effect = np.abs(np.asarray(exact - model.transition(x.at[-12:].set(0.0), u))).max()  # of the sensor errors
    # Sensor errors are ~1e-3 relative: the remainder is second order, far below their effect.
    assert np.abs(np.asarray(split_form - exact)).max() < 1e-4 * effect
    h, C = model.measurement(x[:model.dn])
    assert np.allclose(h + C @ x[model.dn:], model.position(x), atol=1e-15)


def test_handheld_smoothers_at_1hz(setup):
    """At 1 Hz fixes the EKS reaches the report's discrimination level (< 2 cm; here < 1 cm).
    The particle smoothers on this model (RBPS-att 1-2.5 cm, the report's split 40 cm and
    more) are measured by benchmarks/paper_particles.py, not here: each is a long compile; the
    smoothers themselves are tested against exact results in test_particle_smoothers."""
    key = jax.random.PRNGKey(3)
    truth = np.asarray(setup.x_true[setup.epochs, :2])
    scored = H.scored_epochs(setup, 1.0)
    pos = H.smoothed_positions(setup, 1.0, key)
    std = {m: section_std(np.asarray(p) - truth, scored) for m, p in pos.items()}
    assert std["EKS"] < 0.01, std


def test_combined_steps_carry_their_interval_noise(setup):
    """The model's noise over a step of Δt: one IMU step's is the Kalman parts' Qn, Ql; K steps
    combined (the block proposals, ``combine``) carry K steps' worth, which for the integrated
    white noise on (p, v) is what K steps of the kinematics accumulate (the exact
    discretization composes), and K times the per-step noise on the angles and sensors."""
    model, K, dt = setup.models["navigation"], 20, setup.dt
    us = ins_inputs(setup.imu.dv, setup.imu.dtheta, setup.imu.dt, jnp.zeros((setup.T, 3)))
    block = jax.tree_util.tree_map(lambda a: a[100:100 + K], us)
    x = _state(setup, "navigation", 100)
    one = model.transition_cov(x, jax.tree_util.tree_map(lambda a: a[0], block))
    np.testing.assert_allclose(one, jax.scipy.linalg.block_diag(model.Qn, model.Ql), rtol=1e-12, atol=0)
    combined = model.transition_cov(x, model.combine(block))
    F = np.eye(4) + dt * np.eye(4, k=2)  # (p_N, p_E, v_N, v_E): p' = p + v dt
    Q = np.zeros((4, 4))
    for _ in range(K):
        Q = F @ Q @ F.T + np.asarray(one)[:4, :4]
    np.testing.assert_allclose(combined[:4, :4], Q, rtol=1e-9)
    np.testing.assert_allclose(np.diagonal(combined)[4:], K * np.diagonal(one)[4:], rtol=1e-9)
    assert float(model.combine(block).dt) == pytest.approx(K * dt)
    with pytest.raises(ValueError, match="proposal must be 'steps' or 'block'"):
        H.HandheldConfig(proposal="blocks")
