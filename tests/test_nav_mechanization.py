"""Mechanizing error-free increments returns the truth; a stationary IMU senses gravity and
Earth rate."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.nav import earth
from jaxnav.nav.attitude import euler_to_dcm, quat_to_dcm
from jaxnav.nav.mechanization import NavState, mechanize
from jaxnav.sim import scenarios


def start(truth):
    return NavState(truth.lat[0], truth.lon[0], truth.h[0], truth.v_ned[0], truth.q_nb[0])


def position_error(states, truth, stride=1):
    idx = np.arange(stride, truth.t.shape[0], stride)
    d = earth.ned_offset(truth.lat[idx], truth.h[idx], states.lat - truth.lat[idx],
                         states.lon - truth.lon[idx], states.h - truth.h[idx])
    return np.linalg.norm(np.asarray(d), axis=1), idx


@pytest.fixture(scope="module")
def meander():
    return scenarios.meander()


def test_meander_closes(meander):
    tr, imu = meander.truth, meander.imu
    st = mechanize(start(tr), imu.dv, imu.dtheta, imu.dt)
    err, idx = position_error(st, tr)
    assert err.max() < 0.01, err.max()
    assert err[tr.t[idx] <= 60.0].max() < 0.001
    np.testing.assert_allclose(np.linalg.norm(st.q_nb, axis=1), 1.0, atol=1e-12)
    # attitude too: heading within a few µrad
    dC = np.einsum("tij,tik->tjk", np.asarray(jnp.stack([quat_to_dcm(q) for q in st.q_nb[::500]])),
                   np.asarray(jnp.stack([quat_to_dcm(q) for q in tr.q_nb[1::500]])))
    assert np.abs(dC - np.eye(3)).max() < 1e-5


def test_stationary_hour_stays_put():
    sc = scenarios.static(duration=3600.0, rate=100.0, roll=10.0, pitch=-5.0, heading=30.0)
    tr = sc.truth
    st = mechanize(start(tr), sc.imu.dv, sc.imu.dtheta, sc.imu.dt, every=100)
    err, _ = position_error(st, tr, stride=100)
    assert err.max() < 0.001, err.max()


def test_stationary_increments_are_gravity_and_earth_rate():
    lat, h = 40.0, 200.0
    sc = scenarios.static(duration=1.0, rate=100.0, lat=lat, h=h, roll=10.0, pitch=-5.0, heading=30.0)
    C_bn = np.asarray(euler_to_dcm(jnp.deg2rad(jnp.array([10.0, -5.0, 30.0])))).T
    g = np.asarray(earth.gravity_ned(jnp.deg2rad(lat), h))
    w = np.asarray(earth.earth_rate_ned(jnp.deg2rad(lat)))
    np.testing.assert_allclose(sc.imu.dv / 0.01, np.broadcast_to(-C_bn @ g, (100, 3)), atol=1e-12)
    np.testing.assert_allclose(sc.imu.dtheta / 0.01, np.broadcast_to(C_bn @ w, (100, 3)), atol=1e-17)


def test_multi_position_senses_g_and_earth_rate_in_every_attitude():
    euler, imu = scenarios.multi_position(duration=1.0)
    g = earth.gravity(jnp.deg2rad(40.0), 200.0)
    np.testing.assert_allclose(np.linalg.norm(imu.dv[:, 0], axis=1) / 0.01, g, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(imu.dtheta[:, 0], axis=1) / 0.01, earth.OMEGA_IE, rtol=1e-12)
    # the chosen body direction points down: f^b = −g d
    d = scenarios.cube_down_directions()
    np.testing.assert_allclose(-imu.dv[:, 0] / 0.01 / g, d, atol=1e-12)
    assert len({tuple(np.round(v, 6)) for v in d}) == 26


def test_mechanize_validates_shapes(meander):
    with pytest.raises(ValueError, match="dv and dtheta"):
        mechanize(start(meander.truth), meander.imu.dv[:, :2], meander.imu.dtheta, meander.imu.dt)
    with pytest.raises(ValueError, match="every=7"):
        mechanize(start(meander.truth), meander.imu.dv[:10], meander.imu.dtheta[:10], 0.02, every=7)


def test_vmap_over_seeds_equals_loop(meander):
    import jax

    from jaxnav.nav import imu as I

    short = I.Increments(meander.imu.dt[:500], meander.imu.dv[:500], meander.imu.dtheta[:500])
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    batch, _ = I.corrupt_batch(keys, short, I.GRADES["HG1700"])
    s0 = start(meander.truth)
    out = jax.vmap(lambda dv, dth: mechanize(s0, dv, dth, short.dt, every=50))(batch.dv, batch.dtheta)
    for i in range(3):
        one = mechanize(s0, batch.dv[i], batch.dtheta[i], short.dt, every=50)
        np.testing.assert_allclose(out.lat[i], one.lat, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out.v_ned[i], one.v_ned, rtol=0, atol=1e-12)


def test_navigation_refuses_float32(meander):
    import jax

    with jax.enable_x64(False):
        with pytest.raises(RuntimeError, match="float64"):
            mechanize(start(meander.truth), meander.imu.dv[:10], meander.imu.dtheta[:10], 0.02)
