"""The 21-state loosely coupled INS as a :class:`MixedLinearSSM`, for Rao-Blackwellized filters.

State (21,) in canonical order: [p (3) NED metres from a fixed origin, v_ned (3) (m/s), roll,
pitch, yaw (3) (rad, yaw unwrapped), b_a (3), k_a (3), b_g (3), k_g (3)] — the quantities of
:class:`~jaxnav.nav.ins_model.InsModel`, with position in local metres and attitude as Euler
angles so that every state is a plain number a particle can carry and a Kalman filter can
average. A split samples the first ``dn`` states and gives the rest to one Kalman filter per
particle:

- ``'attitude'`` (default): only the three angles are sampled; position, velocity and the 12
  sensor errors are the linear part. Given the attitude path the strapdown step is linear in
  them to first order (the Earth terms' dependence on metres of position or m/s of velocity is
  ~1e-6 of gravity), and the fixes observe the Kalman part directly, so they move the estimate
  rather than only re-weighting particles;
- ``'navigation'``: position, velocity and attitude sampled (the report's split of eqs 37-38,
  carried to 3-D), the sensor errors linear.

Over a fix interval the attitude's prediction includes the gyro biases' uncertainty through
A_n (A_n P_l A_nᵀ + Q_n), so the sampled angles spread as far as the Kalman part's sensor
errors allow, not only by the angle random walk. The step is the strapdown step of
:mod:`jaxnav.nav.mechanization` on increments compensated by the sensor errors, as in
``InsModel``; ``transition`` evaluates it exactly, the split is its first-order expansion in
the linear part at zero (:func:`~jaxnav.core.mixed_linear.first_order_split`).

Process noise per IMU step Δt: the accelerometer white noise vrw² as integrated white noise on
(p, v) per axis, q [[Δt³/3, Δt²/2], [Δt²/2, Δt]] (non-singular, so the sampled part has a
density in either split); arw² Δt on the angles (isotropic gyro noise resolved into small
Euler-angle changes near level flight); the sensor errors random constants plus an optional
random walk. Measurement: the antenna position p + C_nb ℓ (lever arm ℓ in body axes), NED
metres from the origin, σ per axis fixed (``fix_sigma``).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..core.gaussian import Gaussian
from ..core.mixed_linear import MixedLinearSSM, OrderedSplit
from . import earth
from .attitude import euler_to_dcm, euler_to_quat, quat_to_euler
from .ins_model import InsInputs, unpack
from .mechanization import NavState, mechanize_step

Array = jax.Array

# Canonical indices in state order, the sampled part first, and its size.
SPLITS = {
    "attitude": ((6, 7, 8) + tuple(range(6)) + tuple(range(9, 21)), 3),
    "navigation": (tuple(range(21)), 9),
}


@dataclass(frozen=True)
class InsDynamics(OrderedSplit):
    """Static description of the step: the origin (lat0, lon0 [rad], h0 [m]) and the split."""

    lat0: float
    lon0: float
    h0: float
    split: str = "attitude"
    SPLITS = SPLITS

    def geodetic(self, p: Array) -> tuple[Array, Array, Array]:
        """NED metres from the origin -> (lat, lon, h); the inverse of :func:`earth.ned_offset`."""
        M, N = earth.radii(jnp.asarray(self.lat0))
        return (self.lat0 + p[0] / (M + self.h0), self.lon0 + p[1] / ((N + self.h0) * jnp.cos(jnp.asarray(self.lat0))),
                self.h0 - p[2])

    def local(self, lat: Array, lon: Array, h: Array) -> Array:
        return earth.ned_offset(jnp.asarray(self.lat0), jnp.asarray(self.h0), lat - self.lat0, lon - self.lon0,
                                h - self.h0)

    def step(self, c: Array, u: InsInputs) -> Array:
        """One IMU step of the 21 states in canonical order (sensor errors constant)."""
        s = c[9:]
        ba, ka, bg, kg = s[0:3], s[3:6], s[6:9], s[9:12]
        comp = lambda dv, dth: ((dv - ba * u.dt) / (1 + ka), (dth - bg * u.dt) / (1 + kg))  # noqa: E731
        nav = NavState(*self.geodetic(c[0:3]), c[3:6], euler_to_quat(c[6:9]))
        dv, dth = comp(u.dv, u.dtheta)
        new = mechanize_step(nav, comp(u.dv_prev, u.dtheta_prev), dv, dth, u.dt)
        eul = quat_to_euler(new.q_nb)
        yaw = c[8] + jnp.mod(eul[2] - c[8] + jnp.pi, 2 * jnp.pi) - jnp.pi  # unwrap
        return jnp.concatenate([self.local(new.lat, new.lon, new.h), new.v_ned, eul[:2], yaw[None], s])



@dataclass(frozen=True)
class Antenna:
    """The antenna position p + C_nb ℓ as h(x_n) + C x_l for the split."""

    lever_arm: tuple = (0.0, 0.0, 0.0)
    split: str = "attitude"

    def __call__(self, xn: Array) -> tuple[Array, Array]:
        order, dn = SPLITS[self.split]
        at = {i: order.index(i) for i in range(9)}
        eul = xn[jnp.asarray([at[6], at[7], at[8]])] if self.split == "navigation" else xn[:3]
        arm = euler_to_dcm(eul) @ jnp.asarray(self.lever_arm, xn.dtype)
        if self.split == "navigation":
            return xn[jnp.asarray([at[0], at[1], at[2]])] + arm, jnp.zeros((3, 21 - dn), xn.dtype)
        return arm, jnp.eye(3, 21 - dn, at[0] - dn, dtype=xn.dtype)


class InsMixedModel(MixedLinearSSM):
    """See the module docstring. Build with :func:`ins_mixed_model`."""

    def transition(self, x: Array, u: InsInputs) -> Array:
        return self.dynamics.transition(x, u)

    def position(self, x: Array) -> Array:
        """NED position [m] (..., 3) of states x (..., 21)."""
        order = self.dynamics.order
        return x[..., jnp.asarray([order.index(i) for i in range(3)])]

    def canonical(self, x: Array) -> Array:
        """States (..., 21) in canonical order."""
        return x[..., jnp.asarray(np.argsort(self.dynamics.order))]

    def from_ins(self, belief: Gaussian) -> Gaussian:
        """An :class:`~jaxnav.nav.ins_model.InsModel` belief (28-vector mean, 21-dimensional
        error covariance) in this model's states and order. The covariance carries over as it
        is: InsModel's tangent [δp NED, δv, ψ, sensor] matches [p, v, Euler angles, sensor] to
        first order for a near-level attitude with an isotropic attitude block (an isotropic ψ
        covariance is the same in any rotated frame)."""
        o = jnp.asarray(self.dynamics.order)
        return Gaussian(self.state_from_ins(belief.mean), belief.cov[o][:, o])

    def state_from_ins(self, x: Array) -> Array:
        """An :class:`~jaxnav.nav.ins_model.InsModel` state (28,) as this model's state (21,), e.g.
        an EKF's path as the reference of ``interval_noise(..., jacobian=True)``."""
        nav, s = unpack(x)
        c = jnp.concatenate([self.dynamics.local(nav.lat, nav.lon, nav.h), nav.v_ned, quat_to_euler(nav.q_nb), s])
        return c[jnp.asarray(self.dynamics.order)]


def ins_mixed_model(origin, vrw: float, arw: float, fix_sigma, lever_arm=(0.0, 0.0, 0.0),
                    sensor_rw=(0.0, 0.0, 0.0, 0.0), dt: float = 0.02, split: str = "attitude") -> InsMixedModel:
    """origin: (lat0, lon0 [rad], h0 [m]); vrw [m/s/√s], arw [rad/√s]; fix_sigma: σ per axis
    [m] (scalar or (3,)); lever_arm: antenna in body axes [m]; sensor_rw: random-walk densities
    of (b_a, k_a, b_g, k_g) per √s; dt: the IMU interval [s] the noise is built for; split:
    'attitude' or 'navigation' (module docstring)."""
    earth.require_x64()
    if split not in SPLITS:
        raise ValueError(f"split must be one of {sorted(SPLITS)}, got {split!r}")
    for name, v in (("vrw", vrw), ("arw", arw), ("dt", dt)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    sig = np.broadcast_to(np.asarray(fix_sigma, float), (3,))
    if not (np.all(np.isfinite(sig)) and np.all(sig > 0)):
        raise ValueError(f"fix_sigma must be positive [m] (a scalar or 3 values), got {fix_sigma!r}")
    if np.shape(lever_arm) != (3,) or not np.all(np.isfinite(lever_arm)):
        raise ValueError(f"lever_arm must be 3 finite numbers [m], got {lever_arm!r}")
    q = vrw**2
    pv = q * jnp.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    Q = jax.scipy.linalg.block_diag(jnp.kron(pv, jnp.eye(3)), arw**2 * dt * jnp.eye(3),
                                    jnp.diag(jnp.repeat(jnp.asarray(sensor_rw, jnp.float64) ** 2 * dt, 3)))
    order, dn = SPLITS[split]
    Q = Q[jnp.ix_(jnp.asarray(order), jnp.asarray(order))]
    R = jnp.diag(jnp.asarray(sig) ** 2)
    lat0, lon0, h0 = (float(v) for v in origin)
    return InsMixedModel(InsDynamics(lat0, lon0, h0, split), Antenna(tuple(map(float, lever_arm)), split),
                         Q[:dn, :dn], Q[dn:, dn:], R, dn)
