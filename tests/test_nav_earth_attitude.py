"""WGS84 values and attitude algebra against closed forms and each other."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.nav import attitude as att
from jaxnav.nav import earth
from jaxnav.nav.vectors import components, cross


def test_radii_at_equator_and_pole():
    M, N = earth.radii(jnp.array(0.0))
    np.testing.assert_allclose(N, earth.A, rtol=1e-15)
    np.testing.assert_allclose(M, earth.A * (1 - earth.E2), rtol=1e-15)
    M, N = earth.radii(jnp.array(np.pi / 2))
    np.testing.assert_allclose([M, N], [earth.A**2 / earth.B] * 2, rtol=1e-12)


def test_normal_gravity_reference_values():
    # WGS84 (NIMA TR8350.2): γ_e = 9.7803253359, γ_p = 9.8321849378 m/s²
    np.testing.assert_allclose(earth.gravity(jnp.array(0.0), 0.0), 9.7803253359, rtol=1e-12)
    np.testing.assert_allclose(earth.gravity(jnp.array(np.pi / 2), 0.0), 9.8321849378, rtol=1e-10)
    # free-air gradient ≈ −3.086e-6 s⁻² near the surface
    grad = (earth.gravity(jnp.array(0.7), 100.0) - earth.gravity(jnp.array(0.7), 0.0)) / 100.0
    assert -3.10e-6 < grad < -3.07e-6


def test_earth_and_transport_rates():
    lat = 0.6
    w = earth.earth_rate_ned(jnp.array(lat))
    np.testing.assert_allclose(jnp.linalg.norm(w), earth.OMEGA_IE, rtol=1e-15)
    M, N = earth.radii(jnp.array(lat))
    v = jnp.array([3.0, 4.0, 0.0])
    r = earth.transport_rate_ned(jnp.array(lat), 10.0, v)
    np.testing.assert_allclose(r, [4 / (N + 10), -3 / (M + 10), -4 * np.tan(lat) / (N + 10)], rtol=1e-14)


def random_rotations(n=20, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quaternion_dcm_consistency():
    qs = random_rotations()
    for p, q in zip(qs[:10], qs[10:]):
        Cp, Cq = att.quat_to_dcm(jnp.asarray(p)), att.quat_to_dcm(jnp.asarray(q))
        np.testing.assert_allclose(Cp @ Cp.T, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(att.quat_to_dcm(att.quat_mul(p, q)), Cp @ Cq, atol=1e-14)
        v = np.array([0.3, -1.2, 2.0])
        np.testing.assert_allclose(att.quat_rotate(jnp.asarray(p), v), Cp @ v, atol=1e-14)
        back = att.dcm_to_quat(Cp)
        np.testing.assert_allclose(back * np.sign(back[0]), p * np.sign(p[0]), atol=1e-13)


def test_euler_round_trip_and_convention():
    rng = np.random.default_rng(1)
    for _ in range(20):
        e = np.array([rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)])
        C = att.euler_to_dcm(jnp.asarray(e))
        np.testing.assert_allclose(att.dcm_to_euler(C), e, atol=1e-12)
        np.testing.assert_allclose(att.quat_to_dcm(att.euler_to_quat(jnp.asarray(e))), C, atol=1e-14)
    # yaw +90°: the body's forward axis points east
    C = att.euler_to_dcm(jnp.array([0.0, 0.0, np.pi / 2]))
    np.testing.assert_allclose(C @ np.array([1.0, 0, 0]), [0, 1, 0], atol=1e-15)
    # pitch +: nose up, so forward points partly up (negative down)
    C = att.euler_to_dcm(jnp.array([0.0, 0.3, 0.0]))
    assert (C @ np.array([1.0, 0, 0]))[2] < 0


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.5, 3.0, np.pi - 1e-6])
def test_rotation_vector_exp_log(angle):
    axis = np.array([0.2, -0.5, 0.84])
    axis /= np.linalg.norm(axis)
    phi = angle * axis
    q = att.rotvec_to_quat(jnp.asarray(phi))
    np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-15)
    np.testing.assert_allclose(att.quat_to_rotvec(q), phi, atol=1e-12)
    # Rodrigues
    K = np.asarray(att.skew(jnp.asarray(axis)))
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    np.testing.assert_allclose(att.quat_to_dcm(q), R, atol=1e-14)


def test_rotvec_exp_is_differentiable_at_zero():
    J = jax.jacfwd(att.rotvec_to_quat)(jnp.zeros(3))
    np.testing.assert_allclose(J, np.vstack([np.zeros(3), 0.5 * np.eye(3)]), atol=1e-15)


def test_split_vector_helpers_match_numpy():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(3,))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=0, atol=1e-15)  # broadcasting
    np.testing.assert_allclose(np.stack(components(a), axis=-1), a, rtol=0, atol=0)
    # Reverse mode through the split form equals that through indexing.
    f = lambda v: jnp.sum(jnp.sin(cross(v, b)) * att.quat_rotate(att.rotvec_to_quat(v), b))  # noqa: E731
    g = lambda v: jnp.sum(jnp.sin(jnp.cross(v, b)) * (att.quat_to_dcm(att.rotvec_to_quat(v)) @ b))  # noqa: E731
    np.testing.assert_allclose(jax.grad(f)(a[0]), jax.grad(g)(a[0]), rtol=1e-12, atol=1e-14)
