"""Tracking models that are not random walks, for testing filters and adaptation where states are
unobserved and the dynamics are not the identity: a constant-velocity target behind position
fixes, and a coordinated turn behind range-bearing fixes (Bar-Shalom, Li & Kirubarajan 2001,
§6.3 and §11.7).

Each is a :class:`Target`: the :class:`~jaxnav.GaussianSSM` with the true noise, its prior, and
:meth:`Target.simulate`, which draws runs from exactly that model; :meth:`Target.model` gives
the same dynamics with the noise scaled, as a user with a wrong Q or R would have it.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..core.gaussian import Gaussian
from ..core.model import GaussianSSM


def white_acceleration(dt: float, q: float) -> np.ndarray:
    """Q (4, 4) of (p_x, p_y, v_x, v_y) [m, m/s] over dt [s] under white acceleration of power
    spectral density q [m²/s³] per axis."""
    b = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    Q = np.zeros((4, 4))
    Q[np.ix_([0, 2], [0, 2])] = b
    Q[np.ix_([1, 3], [1, 3])] = b
    return Q


class Target(eqx.Module):
    """f, h: transition and measurement; Q (n, n), R (m, m): the true noise; prior: the belief
    about x_0 the runs are drawn from."""

    f: Callable = eqx.field(static=True)
    h: Callable = eqx.field(static=True)
    Q: np.ndarray
    R: np.ndarray
    prior: Gaussian

    def model(self, q_scale: float = 1.0, r_scale: float = 1.0) -> GaussianSSM:
        """The model with Q x q_scale and R x r_scale."""
        return GaussianSSM(self.f, self.h, q_scale * jnp.asarray(self.Q), r_scale * jnp.asarray(self.R))

    def simulate(self, key, runs: int, steps: int) -> tuple[jax.Array, jax.Array]:
        """States (runs, steps, n) and measurements (runs, steps, m), x_0 from the prior."""
        n, m = self.Q.shape[0], self.R.shape[0]
        LQ = np.linalg.cholesky(self.Q + 1e-300 * np.eye(n))  # a zero-noise state is allowed
        LR, L0 = np.linalg.cholesky(self.R), np.linalg.cholesky(self.prior.cov)

        def one(k):
            k0, k1, k2 = jax.random.split(k, 3)

            def step(x, w):
                x = self.f(x) + w
                return x, x

            x0 = self.prior.mean + L0 @ jax.random.normal(k0, (n,))
            _, xs = jax.lax.scan(step, x0, jax.random.normal(k1, (steps, n)) @ LQ.T)
            return xs, jax.vmap(self.h)(xs) + jax.random.normal(k2, (steps, m)) @ LR.T

        return jax.vmap(one)(jax.random.split(key, runs))


def constant_velocity(dt: float = 1.0, q: float = 0.1, sigma: float = 1.0) -> Target:
    """A 2-D constant-velocity target (p_x, p_y, v_x, v_y) with white-acceleration noise of PSD q
    [m²/s³], position fixes of σ [m] every dt [s]; prior N(0, I)."""
    F = np.block([[np.eye(2), dt * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    H = np.eye(2, 4)
    return Target(lambda x: F @ x, lambda x: H @ x, white_acceleration(dt, q), sigma**2 * np.eye(2),
                  Gaussian(np.zeros(4), np.eye(4)))


def _turn(x, dt):
    px, py, vx, vy, w = x[0], x[1], x[2], x[3], x[4]
    wt = w * dt
    small = jnp.abs(wt) < 1e-6
    ws = jnp.where(small, 1.0, w)  # sin(ωt)/ω and (1 - cos ωt)/ω by their series near ω = 0
    s = jnp.where(small, dt - w**2 * dt**3 / 6, jnp.sin(wt) / ws)
    c = jnp.where(small, w * dt**2 / 2, (1 - jnp.cos(wt)) / ws)
    return jnp.stack([px + s * vx - c * vy, py + c * vx + s * vy, jnp.cos(wt) * vx - jnp.sin(wt) * vy,
                      jnp.sin(wt) * vx + jnp.cos(wt) * vy, w])


def coordinated_turn(dt: float = 1.0, q: float = 0.1, q_turn: float = 1e-7, sigma_range: float = 1.0,
                     sigma_bearing_deg: float = 0.1) -> Target:
    """A coordinated turn (p_x, p_y, v_x, v_y, ω) [m, m/s, rad/s] with white acceleration of PSD
    q [m²/s³] and a turn rate that random-walks with PSD q_turn [rad²/s³], seen every dt [s] in
    range [m] and bearing [rad] from the origin. The prior starts 2 km east heading north at
    10 m/s in a 500 m turn, so the runs stay 1-7 km from the sensor."""
    Q = np.zeros((5, 5))
    Q[:4, :4] = white_acceleration(dt, q)
    Q[4, 4] = q_turn * dt
    R = np.diag([sigma_range**2, np.deg2rad(sigma_bearing_deg) ** 2])

    def h(x):
        return jnp.stack([jnp.hypot(x[0], x[1]), jnp.arctan2(x[1], x[0])])

    prior = Gaussian(np.array([2000.0, 0.0, 0.0, 10.0, 0.02]), np.diag([4.0, 4.0, 1.0, 1.0, 1e-4]))
    return Target(lambda x: _turn(x, dt), h, Q, R, prior)
