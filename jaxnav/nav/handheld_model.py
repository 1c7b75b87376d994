"""The report's 19-state hand-held model (§4.3, eqs 37-38) as a :class:`MixedLinearSSM`.

State x (19,) with the report's split (``split='navigation'``) = [x_n (7), x_l (12)]:
    x_n = [p_N, p_E (m, local level), v_N, v_E (m/s), roll, pitch, yaw (rad)]   (eq 37)
    x_l = [b_a (3) (m/s²), k_a (3), b_g (3) (rad/s), k_g (3)]                     (eq 38)
The navigation part is nonlinear (it is sampled by a Rao-Blackwellized filter); the sensor
errors are linear given it (one Kalman filter per particle). The filter estimates the
navigation solution itself, so its errors are the report's error states.

``split='attitude'`` orders the state [angles (3), p (2), v (2), sensor errors (12)] and
samples only the angles: given the attitude path, position and velocity are linear too (the
Earth terms' dependence on a few metres of position is ~1e-6 of gravity), and the camera then
observes the Kalman part directly. Over an interval between fixes the navigation states
hardly diffuse (their process noise is a velocity random walk), so with the report's split
the fixes can only select particles, never move them; see the README for what that does.

The model is two-dimensional: the detector moves at a constant height over a floor, so the
vertical position and velocity are held (not estimated); roll and pitch still couple gravity
into the horizontal channels. One IMU interval is the strapdown step of
:mod:`jaxnav.nav.mechanization` (Earth rate, gravity, Coriolis) from a state at height h0 with
zero vertical velocity, on increments compensated by the sensor errors (inverting eq 34).
Yaw is carried unwrapped (continuous through ±π), so particles and sigma points average it
as a plain number.

The split needs x_n' = f_n(x_n) + A_n(x_n) x_l: :class:`HandheldDynamics` gives the step's
first-order expansion in x_l at x_l = 0 (A_n by forward-mode autodiff). The sensor errors
are ~1e-3 relative, so the neglected second-order term is ~1e-6 of an increment's error:
far below the noise. ``transition`` (used by the EKF, UKF and the plain particle filters)
evaluates the step exactly.

Process noise per interval Δt: the accelerometer white noise q = vrw² acts on (p, v) as
integrated white noise, Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]] per axis (non-singular, so the
particle filters have a transition density); the gyro noise arw² Δt on the angles; the sensor
errors are random constants plus an optional random walk (``sensor_rw``).
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp

from ..core.mixed_linear import MixedLinearSSM, OrderedSplit
from . import earth
from .attitude import euler_to_quat, quat_to_euler
from .ins_model import InsInputs, combine_inputs
from .mechanization import NavState, mechanize_step

Array = jax.Array


# Canonical order of the 19 states: p (0:2), v (2:4), angles (4:7), sensor errors (7:19).
# A split lists the canonical indices in state order, the sampled (nonlinear) part first.
SPLITS = {
    "navigation": (tuple(range(19)), 7),  # eqs 37-38: position, velocity, attitude sampled
    "attitude": ((4, 5, 6, 0, 1, 2, 3) + tuple(range(7, 19)), 3),  # only the angles sampled
}


@dataclass(frozen=True)
class HandheldDynamics(OrderedSplit):
    """Static description of the step (hashable, so it can sit in a static field): the local
    frame's origin lat0, lon0 [rad], the constant height h0 [m] and the split."""

    lat0: float
    lon0: float
    h0: float
    split: str = "navigation"
    SPLITS = SPLITS

    def to_local(self, lat: Array, lon: Array) -> Array:
        """(lat, lon) [rad] -> (p_N, p_E) [m] from the origin (a fixed linear map)."""
        return earth.ned_offset(jnp.asarray(self.lat0), jnp.asarray(self.h0), lat - self.lat0, lon - self.lon0,
                                jnp.zeros_like(lat))[..., :2]

    def from_local(self, p: Array) -> tuple[Array, Array]:
        M, N = earth.radii(jnp.asarray(self.lat0))
        return (self.lat0 + p[0] / (M + self.h0),
                self.lon0 + p[1] / ((N + self.h0) * jnp.cos(jnp.asarray(self.lat0))))

    def step(self, c: Array, u: InsInputs) -> Array:
        """One interval of the 19 states in canonical order (sensor errors constant)."""
        xn, s = c[:7], c[7:]
        ba, ka, bg, kg = s[0:3], s[3:6], s[6:9], s[9:12]
        comp = lambda dv, dth: ((dv - ba * u.dt) / (1 + ka), (dth - bg * u.dt) / (1 + kg))  # noqa: E731
        lat, lon = self.from_local(xn[0:2])
        v = jnp.concatenate([xn[2:4], jnp.zeros(1, xn.dtype)])
        nav = NavState(lat, lon, jnp.asarray(self.h0, xn.dtype), v, euler_to_quat(xn[4:7]))
        dv, dth = comp(u.dv, u.dtheta)
        new = mechanize_step(nav, comp(u.dv_prev, u.dtheta_prev), dv, dth, u.dt)
        eul = quat_to_euler(new.q_nb)
        yaw = xn[6] + jnp.mod(eul[2] - xn[6] + jnp.pi, 2 * jnp.pi) - jnp.pi  # unwrap
        return jnp.concatenate([self.to_local(new.lat, new.lon), new.v_ned[:2], eul[:2], yaw[None], s])



@dataclass(frozen=True)
class Camera:
    """The tracked target's horizontal position, y = h(x_n) + C x_l, for the split."""

    split: str = "navigation"

    def __call__(self, xn: Array) -> tuple[Array, Array]:
        order, dn = SPLITS[self.split]
        pos = [order.index(i) for i in (0, 1)]
        if all(p < dn for p in pos):
            return xn[jnp.asarray(pos)], jnp.zeros((2, 19 - dn), xn.dtype)
        return jnp.zeros(2, xn.dtype), jnp.eye(2, 19 - dn, pos[0] - dn, dtype=xn.dtype)


def _noise(dt, vrw: float, arw: float, sensor_rw: tuple[float, float, float, float], split: str) -> Array:
    """Q (19, 19) over an interval ``dt`` [s] in the split's state order (see the module doc)."""
    q = vrw**2
    pv = q * jnp.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    Q = jax.scipy.linalg.block_diag(jnp.kron(pv, jnp.eye(2)),  # order (p_N, p_E, v_N, v_E)
                                    arw**2 * dt * jnp.eye(3),
                                    jnp.diag(jnp.repeat(jnp.asarray(sensor_rw, jnp.float64) ** 2 * dt, 3)))
    order = jnp.asarray(SPLITS[split][0])
    return Q[jnp.ix_(order, order)]


class HandheldModel(MixedLinearSSM):
    """See the module docstring. Build with :func:`handheld_model`. ``densities``: (vrw, arw,
    sensor_rw), which give the noise of a combined step (:meth:`combine`) over its Δt."""

    densities: tuple = eqx.field(static=True, default=None)

    def transition(self, x: Array, u: InsInputs) -> Array:
        return self.dynamics.transition(x, u)

    def transition_cov(self, x: Array, u: InsInputs) -> Array:
        # Over u.dt (one IMU step: block_diag(Qn, Ql); a combined step: its own, with Δt³ terms).
        if self.densities is None:  # built by hand: the fixed per-step noise
            return super().transition_cov(x, u)
        return _noise(u.dt, *self.densities, self.dynamics.split)

    def combine(self, us: InsInputs) -> InsInputs:
        return combine_inputs(us)  # for the block proposals (jaxnav.core.held)

    def position(self, x: Array) -> Array:
        """(p_N, p_E) [m] of states x (..., 19)."""
        order = self.dynamics.order
        return x[..., jnp.asarray([order.index(0), order.index(1)])]


def handheld_model(origin: tuple[float, float, float], dt: float, vrw: float, arw: float, fix_sigma: float,
                   sensor_rw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
                   split: str = "navigation") -> HandheldModel:
    """origin: (lat0, lon0 [rad], h0 [m]); dt: the IMU interval [s]; vrw [m/s/√s], arw
    [rad/√s]: white-noise densities; fix_sigma: camera σ per axis [m]; sensor_rw: random-walk
    densities of (b_a, k_a, b_g, k_g) per √s. split: 'navigation' (the report's eqs 37-38:
    position, velocity and attitude sampled) or 'attitude' (only the three angles sampled;
    position and velocity join the Kalman part, which then sees the fixes directly)."""
    earth.require_x64()
    if split not in SPLITS:
        raise ValueError(f"split must be one of {sorted(SPLITS)}, got {split!r}")
    densities = (float(vrw), float(arw), tuple(map(float, sensor_rw)))
    Q = _noise(dt, *densities, split)
    dn = SPLITS[split][1]
    R = fix_sigma**2 * jnp.eye(2)
    return HandheldModel(HandheldDynamics(*map(float, origin), split=split), Camera(split), Q[:dn, :dn], Q[dn:, dn:],
                         R, dn, densities)
