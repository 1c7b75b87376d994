"""Particle filters on a small INS-like model (issue 39): a vehicle dead-reckoning from a gyro and
an accelerometer with constant biases, behind sparse position fixes. The full-state UPF's
weights collapse there (each particle's UKF carries the biases' wide uncertainty, the
transition density almost none); the Rao-Blackwellized UPF, sampling only the heading, keeps
them and tracks as well as the EKF."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn

DT, T, EVERY = 0.1, 300, 10  # 30 s, a fix every second
SIGMA_FIX = 0.1  # m


def dynamics(xn, u):
    """Heading ψ = x_n; x_l = [p (2), v (2), b_a (body-x accelerometer bias), b_g (gyro bias)];
    u = [ω, a_x, a_y] the measured rate and specific force (body axes)."""
    c, s = jnp.cos(xn[0]), jnp.sin(xn[0])
    rot = jnp.array([[c, -s], [s, c]])
    fn = xn + u[0] * DT
    An = jnp.zeros((1, 6)).at[0, 5].set(-DT)
    fl = jnp.concatenate([jnp.zeros(2), rot @ u[1:] * DT, jnp.zeros(2)])
    Al = (jnp.eye(6).at[0:2, 2:4].set(DT * jnp.eye(2)).at[2:4, 4].set(-rot[:, 0] * DT))
    return fn, An, fl, Al


def measurement(xn):
    return jnp.zeros(2), jnp.zeros((2, 6)).at[:, 0:2].set(jnp.eye(2))


# Random constants that drift by their 1σ over an hour (a transition density in every direction,
# which the full-state UPF's weight needs), white rate and acceleration noise, tiny position noise.
SIG_BA, SIG_BG = 0.05, 0.01
Ql = jnp.diag(jnp.array([1e-8, 1e-8, 1e-4, 1e-4, SIG_BA**2 * DT / 3600, SIG_BG**2 * DT / 3600]))
Qn = jnp.array([[1e-6]])
MODEL = jn.MixedLinearSSM(dynamics, measurement, Qn, Ql, SIGMA_FIX**2 * jnp.eye(2), dn=1)
PRIOR = jn.Gaussian(jnp.zeros(7), jnp.diag(jnp.array([0.05, 0.1, 0.1, 0.05, 0.05, SIG_BA, SIG_BG]) ** 2))


def simulate(key):
    """(truth (T, 7), fixes (T, 2), mask (T,), controls (T, 3)) of a run along a weaving path."""
    k0, kw, kv = jax.random.split(key, 3)
    k = jnp.arange(T)
    us = jnp.stack([0.3 * jnp.sin(0.04 * k), 0.5 * jnp.cos(0.03 * k), 0.1 * jnp.sin(0.05 * k)], axis=1)
    x0 = PRIOR.mean + jnp.linalg.cholesky(PRIOR.cov) @ jax.random.normal(k0, (7,))
    L = jnp.linalg.cholesky(jax.scipy.linalg.block_diag(Qn, Ql))

    def step(x, inp):
        u, e = inp
        x = MODEL.transition(x, u) + L @ e
        return x, x

    _, xs = jax.lax.scan(step, x0, (us, jax.random.normal(kw, (T, 7))))
    mask = (k + 1) % EVERY == 0
    ys = xs[:, 1:3] + SIGMA_FIX * jax.random.normal(kv, (T, 2))
    return xs, ys, jnp.broadcast_to(mask[:, None], (T, 2)), us


@pytest.fixture(scope="module")
def runs():
    """Six runs: the EKF's, the full-state UPF's and the RBUPF's filtered position errors and
    the particle filters' ESS at the fixes."""
    def one(key):
        xs, ys, mask, us = simulate(key)
        k_pf = jax.random.fold_in(key, 1)
        ekf = jn.ekf(MODEL, PRIOR, ys, us=us, mask=mask)
        upf = jn.upf(MODEL, PRIOR, ys, us=us, mask=mask, key=k_pf, num_particles=100)
        rb = jn.rbupf(MODEL, PRIOR, ys, us=us, mask=mask, key=k_pf, num_particles=100)
        at = jnp.arange(EVERY - 1, T, EVERY)

        def err(mean):
            return jnp.linalg.norm(mean[at, 1:3] - xs[at, 1:3], axis=-1)

        return {"ekf": err(ekf.mean), "upf": err(upf.mean), "rb": err(rb.mean),
                "ess_upf": upf.ess[at], "ess_rb": rb.ess[at], "heading_rb": rb.mean[at, 0] - xs[at, 0],
                "heading_sd": jnp.sqrt(rb.cov[at, 0, 0])}

    return jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(3), 6)))


def test_full_state_upf_weights_collapse_on_constant_biases(runs):
    """The mechanism (benchmarks/particles_ins_weights.py measures it on the INS): the UPF's
    per-particle covariance of the biases stays near the prior while their transition density
    is 10⁻⁵ of it, so the importance weight picks one particle at nearly every fix."""
    assert np.median(runs["ess_upf"]) < 0.05 * 100, np.median(runs["ess_upf"])


def test_rao_blackwellized_upf_keeps_its_weights_and_tracks_like_the_ekf(runs):
    """The RBUPF keeps a median ESS above 10 % of N at the fixes in every run, its filtered
    position error is within 20 % of the EKF's (RMS over runs and fixes after the first 5 s),
    and its heading error is consistent with its own σ (normalized RMS within [0.5, 2])."""
    assert np.all(np.median(runs["ess_rb"], axis=1) > 10), np.median(runs["ess_rb"], axis=1)
    late = slice(5, None)
    rms = {k: np.sqrt(np.mean(runs[k][:, late] ** 2)) for k in ("ekf", "rb", "upf")}
    assert rms["rb"] < 1.2 * rms["ekf"], rms
    z = np.sqrt(np.mean((runs["heading_rb"][:, late] / runs["heading_sd"][:, late]) ** 2))
    assert 0.5 < z < 2.0, z
