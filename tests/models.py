"""Small nonlinear test models shared by several test modules."""

import jax.numpy as jnp
import numpy as np

import jaxnav as jn


def lorenz96_step(x, dt=0.02, forcing=8.0):
    """One RK4 step of the Lorenz-96 system (n ≥ 4)."""

    def rhs(z):
        return (jnp.roll(z, -1) - jnp.roll(z, 2)) * jnp.roll(z, 1) - z + forcing

    k1 = rhs(x)
    k2 = rhs(x + 0.5 * dt * k1)
    k3 = rhs(x + 0.5 * dt * k2)
    k4 = rhs(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def lorenz_model(n=6, q=0.05, r=0.5):
    """Lorenz-96 observing every second component through a mild quadratic."""
    m = len(range(0, n, 2))
    return jn.GaussianSSM(
        f=lorenz96_step, h=lambda x: x[::2] + 0.05 * x[::2] ** 2, Q=q * np.eye(n), R=r * np.eye(m)
    )


def simulate(model, prior, T, seed):
    """Draw (xs (T, n), ys (T, m)) from a GaussianSSM without controls."""
    rng = np.random.default_rng(seed)
    x = np.asarray(prior.mean) + np.linalg.cholesky(prior.cov) @ rng.normal(size=prior.mean.shape[0])
    Lq, Lr = np.linalg.cholesky(model.Q), np.linalg.cholesky(model.R)
    xs, ys = [], []
    for _ in range(T):
        x = np.asarray(model.f(x)) + Lq @ rng.normal(size=x.shape[0])
        xs.append(x)
        ys.append(np.asarray(model.h(x)) + Lr @ rng.normal(size=Lr.shape[0]))
    return np.array(xs), np.array(ys)


# A 2-state linear-Gaussian model (position-velocity with damping) observed in its first
# component, shared by the particle filter and particle smoother tests.
LG_A = np.array([[1.0, 0.1], [0.0, 0.95]])
LG_H = np.array([[1.0, 0.0]])
LG_Q = np.diag([0.02, 0.05])
LG_R = np.array([[0.3]])
LG_M0, LG_P0 = np.array([0.5, -0.2]), np.diag([1.0, 0.5])


def linear_gaussian(T, seed=4):
    """(model, prior, ys (T, 1)) of the shared linear-Gaussian model, one simulated path."""
    model = jn.GaussianSSM(f=lambda x: jnp.asarray(LG_A) @ x, h=lambda x: jnp.asarray(LG_H) @ x, Q=LG_Q, R=LG_R)
    rng = np.random.default_rng(seed)
    x, ys = LG_M0 + np.linalg.cholesky(LG_P0) @ rng.normal(size=2), []
    for _ in range(T):
        x = LG_A @ x + np.linalg.cholesky(LG_Q) @ rng.normal(size=2)
        ys.append(LG_H @ x + np.sqrt(LG_R[0]) * rng.normal(size=1))
    return model, jn.Gaussian(jnp.asarray(LG_M0), jnp.asarray(LG_P0)), jnp.asarray(np.array(ys))
