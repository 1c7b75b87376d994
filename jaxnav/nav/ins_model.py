"""The loosely coupled INS as a jaxnav state-space model (report §3).

State x (22,) stored as the navigation solution plus sensor errors:
    [lat, lon (rad), h (m), v_ned (3) (m/s), q_nb (4), b_a (3) (m/s²), k_a (3), b_g (3) (rad/s), k_g (3)]
Tangent (error) space, the report's 21 error states:
    [δp (3) north/east/down (m), δv (3) (m/s), ψ (3) (rad, nav-frame attitude error),
     δb_a (3), δk_a (3), δb_g (3), δk_g (3)]
Both layouts are named in :attr:`InsModel.state_fields` and :attr:`InsModel.tangent_fields`
(use the names, not the indices: a subclass adds sensor states), with x ⊕ δ moving the
position by δp metres along NED, rotating the attitude by ψ in the navigation frame
(q ← exp(ψ) ⊗ q) and adding the rest. Covariances live in this space.

Dynamics, one IMU interval: compensate the increments with the current sensor-error estimate
(Δv = (Δṽ − b_a Δt)/(1 + k_a), Δθ = (Δθ̃ − b_g Δt)/(1 + k_g), inverting eq 34), then the
strapdown step of :mod:`jaxnav.nav.mechanization`. Sensor errors are random constants (the
simulation's model, eq 34) with an optional small random walk. Process noise per step: the
accelerometer white noise as velocity random walk (vrw² Δt on δv) and the gyro white noise as
angle random walk (arw² Δt on ψ); both are isotropic, so resolving them through C_nb changes
nothing.

Measurement: the antenna position, p + C_nb ℓ^b (lever arm ℓ^b in the body frame), expressed
as NED metres from a fixed origin (a fixed smooth change of coordinates of lat/lon/h, so the
fixes and the prediction share it), and with ``observe_velocity=True`` also the antenna
velocity, v + C_nb (ω × ℓ^b) with ω the step's measured rate (Earth and transport rates, below
1e-4 rad/s, left out). R comes per step with the controls (each fix's own σ).

A land vehicle neither slides sideways nor leaves the road: with ``nhc_point`` (a point of
the body, in body axes from the IMU [m], typically the rear axle) the measurement gains that
point's body-frame lateral and vertical velocity, C_bn v + ω × r^b (two components), observed
as zero with the σ given in the controls (non-holonomic constraint, NHC). It ties the attitude
to the direction of travel: it bounds the lateral and vertical velocity errors and, in a turn,
removes the part of the velocity error that the turn would swing across the track.

Because the filtered mean *is* the corrected navigation solution and the sensor-error
estimates compensate the next increments, the filter is closed-loop by construction: no
separate error reset is needed, and the EKF's Jacobians (jax.jacfwd through the step) are the
discrete psi-angle error model (checked against the analytic one in the tests).

Controls per step, ``InsInputs``: increments, previous increments (two-sample corrections),
Δt and the fix σ (used only at fix steps).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..core.gaussian import Gaussian
from ..core.model import StateSpaceModel, _rows
from . import earth
from .attitude import quat_conj, quat_mul, quat_normalize, quat_rotate, quat_to_euler, quat_to_rotvec, rotvec_to_quat
from .imu import triad_matrix
from .mechanization import NavState, mechanize_step

Array = jax.Array


class InsInputs(eqx.Module):
    """Per-step controls (leading axis T when batched over time): dv, dtheta (3,) measured
    increments; dv_prev, dtheta_prev (3,) the previous ones; dt (); sigma (m,) σ of the measurement's
    components (the fix's NED position σ [m], then velocity σ [m/s] and NHC σ where observed)."""

    dv: Array
    dtheta: Array
    dv_prev: Array
    dtheta_prev: Array
    dt: Array
    sigma: Array


def ins_inputs(dv: Array, dtheta: Array, dt: Array, sigma: Array) -> InsInputs:
    """Build per-step controls from increments (T, 3), intervals (T,) and fix σ (T, 3)."""
    return InsInputs(dv, dtheta, jnp.concatenate([dv[:1], dv[:-1]]), jnp.concatenate([dtheta[:1], dtheta[:-1]]),
                     jnp.asarray(dt), jnp.asarray(sigma))


def combine_inputs(us: InsInputs) -> InsInputs:
    """A block of steps' controls (leading axis K) as one step's: the summed increments over
    the summed Δt (the previous increments equal to them: no coning or sculling term), the
    last step's σ."""
    dv, dth = us.dv.sum(0), us.dtheta.sum(0)
    return InsInputs(dv, dth, dv, dth, us.dt.sum(0), us.sigma[-1])


class InsModel(StateSpaceModel):
    """Loosely coupled INS/position-fix model; see the module docstring.

    origin: (lat0, lon0, h0) of the measurement frame. lever_arm: antenna in body axes [m].
    vrw [m/s/√s], arw [rad/√s]: white-noise densities of the IMU. bias_rw (4,): random-walk
    densities of (b_a, k_a, b_g, k_g) per √s (0: random constants). observe_velocity: the
    measurement is [antenna position (3), antenna velocity NED (3)] and ``InsInputs.sigma`` (6,).
    nhc_point (3,) or None: append the non-holonomic pseudo-measurement (that point's lateral
    and vertical body velocity, observed as 0) to the measurement, and its two σ to sigma.
    misalignment (2, 3) or None: known non-orthogonality angles (n_yx, n_zx, n_zy) [rad] of the
    accelerometer and gyro triads (:func:`jaxnav.nav.imu.triad_matrix`), e.g. from a
    multi-position calibration, compensated with the estimated scale factors as
    (I + S + N)⁻¹ (ỹ − b Δt); None: the diagonal model of eq 34.
    """

    origin: Array
    lever_arm: Array
    vrw: Array
    arw: Array
    bias_rw: Array
    nhc_point: Array | None
    misalignment: Array | None
    observe_velocity: bool = eqx.field(static=True)

    euclidean = False

    def __init__(self, origin, vrw, arw, lever_arm=(0.0, 0.0, 0.0), bias_rw=(0.0, 0.0, 0.0, 0.0),
                 observe_velocity: bool = False, nhc_point=None, misalignment=None):
        earth.require_x64()
        self.origin = jnp.asarray(origin, jnp.float64)
        self.lever_arm = jnp.asarray(lever_arm, jnp.float64)
        self.vrw = jnp.asarray(vrw, jnp.float64)
        self.arw = jnp.asarray(arw, jnp.float64)
        self.bias_rw = jnp.asarray(bias_rw, jnp.float64)
        self.observe_velocity = bool(observe_velocity)
        self.nhc_point = None if nhc_point is None else jnp.asarray(nhc_point, jnp.float64)
        self.misalignment = None if misalignment is None else jnp.asarray(misalignment, jnp.float64).reshape(2, 3)

    sensor_groups = 4  # (b_a, k_a, b_g, k_g), three each
    SENSOR_NAMES = ("b_a", "k_a", "b_g", "k_g", "n_a", "n_g")  # the groups in order; n_*: non-orthogonality

    @property
    def state_fields(self) -> dict[str, slice]:
        """Where each named part lies in the stored state: lat, lon, h, v_ned, q_nb, then the
        sensor-error groups (b_a, k_a, b_g, k_g[, n_a, n_g]) and ``sensor`` (all of them)."""
        return _slices([("lat", 1), ("lon", 1), ("h", 1), ("v_ned", 3), ("q_nb", 4)], self._sensor_sizes())

    @property
    def tangent_fields(self) -> dict[str, slice]:
        """Where each named part lies in the tangent (error) space, the covariances' rows:
        position (δp NED [m]), velocity, attitude (ψ), then the sensor-error groups and ``sensor``."""
        return _slices([("position", 3), ("velocity", 3), ("attitude", 3)], self._sensor_sizes())

    def _sensor_sizes(self) -> list[tuple[str, int]]:
        return [(n, 3) for n in self.SENSOR_NAMES[:self.sensor_groups]]

    def with_noise(self, vrw=None, arw=None, bias_rw=None) -> "InsModel":
        """This model with other noise densities (None: keep; values may be traced), every other
        setting (lever arm, constraints, misalignment) kept."""
        new = {name: jnp.asarray(v, jnp.float64) for name, v in (("vrw", vrw), ("arw", arw), ("bias_rw", bias_rw))
               if v is not None}
        return eqx.tree_at(lambda m: [getattr(m, k) for k in new], self, list(new.values()))

    def compensate(self, sensor: Array, dv: Array, dtheta: Array, dt: Array) -> tuple[Array, Array]:
        """Measured increments (3,) less the sensor errors (12,) = (b_a, k_a, b_g, k_g): eq 34
        inverted, or with ``misalignment`` the full triad model (I + S + N)⁻¹ (ỹ − b Δt)."""
        return self._compensate(jnp.split(sensor, self.sensor_groups), dv, dtheta, dt)

    def _angles(self, errors):
        return None if self.misalignment is None else (self.misalignment[0], self.misalignment[1])

    def _compensate(self, errors, dv, dtheta, dt):
        ba, ka, bg, kg = errors[:4]
        angles = self._angles(errors)
        if angles is None:
            return (dv - ba * dt) / (1 + ka), (dtheta - bg * dt) / (1 + kg)
        Ta, Tg = triad_matrix(ka, angles[0]), triad_matrix(kg, angles[1])
        return jnp.linalg.solve(Ta, dv - ba * dt), jnp.linalg.solve(Tg, dtheta - bg * dt)

    def transition(self, x: Array, u: InsInputs) -> Array:
        return self._transition(x, u, None)

    def _transition(self, x, u, lat0):
        # lat0: x's latitude is relative to it (the sigma-point forms below); None: absolute.
        nav, s = unpack(x)
        errors = jnp.split(s, self.sensor_groups)  # one split: its derivative is one concatenation
        dv, dth = self._compensate(errors, u.dv, u.dtheta, u.dt)
        prev = self._compensate(errors, u.dv_prev, u.dtheta_prev, u.dt)
        return pack(mechanize_step(nav, prev, dv, dth, u.dt, lat0), s)

    def combine(self, us: InsInputs) -> InsInputs:
        return combine_inputs(us)

    def transition_cov(self, x: Array, u: InsInputs) -> Array:
        q = jnp.concatenate([
            jnp.zeros(3), jnp.full(3, self.vrw**2), jnp.full(3, self.arw**2), jnp.repeat(self.bias_rw**2, 3)
        ])
        return jnp.diag(q * u.dt)

    def antenna_position(self, x: Array) -> Array:
        """The antenna's position (3,), NED metres from the origin."""
        nav, _ = unpack(x)
        lat0, lon0, h0 = self.origin[0], self.origin[1], self.origin[2]
        p = earth.ned_offset(lat0, h0, nav.lat - lat0, nav.lon - lon0, nav.h - h0)
        return p + quat_rotate(nav.q_nb, self.lever_arm)

    def observation(self, x: Array, u: InsInputs) -> Array:
        parts = [self.antenna_position(x)]
        if not (self.observe_velocity or self.nhc_point is not None):
            return parts[0]
        nav, _ = unpack(x)
        omega = u.dtheta / jnp.where(u.dt > 0, u.dt, 1.0)  # zero-length steps: no rate
        if self.observe_velocity:
            parts.append(nav.v_ned + quat_rotate(nav.q_nb, jnp.cross(omega, self.lever_arm)))
        if self.nhc_point is not None:
            v_b = quat_rotate(quat_conj(nav.q_nb), nav.v_ned) + jnp.cross(omega, self.nhc_point)
            parts.append(v_b[1:])
        return jnp.concatenate(parts)

    def observation_cov(self, x: Array, u: InsInputs) -> Array:
        return jnp.diag(u.sigma**2)

    def retract(self, x: Array, dx: Array) -> Array:
        return self._retract(x, dx, None)

    def _retract(self, x, dx, lat0):
        nav, s = unpack(x)
        dn, de, dd, dv, psi, ds = jnp.split(dx, [1, 2, 3, 6, 9])
        lat_abs = nav.lat if lat0 is None else lat0 + nav.lat
        M, N = earth.radii(lat_abs)
        lat = nav.lat + dn[0] / (M + nav.h)
        lon = nav.lon + de[0] / ((N + nav.h) * jnp.cos(lat_abs))
        q = quat_normalize(quat_mul(rotvec_to_quat(psi), nav.q_nb))
        return pack(NavState(lat, lon, nav.h - dd[0], nav.v_ned + dv, q), s + ds)

    def local(self, x: Array, x2: Array) -> Array:
        return self._local(x, x2, None)

    def _local(self, x, x2, lat0):
        a, sa = unpack(x)
        b, sb = unpack(x2)
        lat_abs = a.lat if lat0 is None else lat0 + a.lat
        M, N = earth.radii(lat_abs)
        dp = jnp.stack([(b.lat - a.lat) * (M + a.h), (b.lon - a.lon) * (N + a.h) * jnp.cos(lat_abs), a.h - b.h])
        psi = quat_to_rotvec(quat_mul(b.q_nb, quat_conj(a.q_nb)))
        return jnp.concatenate([dp, b.v_ned - a.v_ned, psi, sb - sa])

    # Sigma points about x as offsets from x's own latitude and longitude: their transitions
    # then differ without the rounding of absolute radians (~1e-16 rad, 0.7 nm each), which a
    # small-α rule's weights (~1/α²) would lift to ~0.3 mm per step at α = 0.0005. (The
    # measurement needs no such form: it is linear in latitude, and the ± points' roundings
    # about the mean cancel in pairs.)
    def _relative(self, x):
        nav, _ = unpack(x)
        return x.at[:2].set(0.0), nav.lat, nav.lon

    def transition_points(self, x, dx, u, center):
        rel, lat0, lon0 = self._relative(x)
        N = dx.shape[0]
        Y = jax.vmap(lambda r, d: self._transition(self._retract(r, d, lat0), u, lat0))(_rows(rel, N), dx)
        ref = Y[0] if center else self._transition(rel, u, lat0)
        D = jax.vmap(lambda r, y: self._local(r, y, lat0))(_rows(ref, N), Y)
        return ref.at[:2].add(jnp.stack([lat0, lon0])), D

    def tangent_dim(self, x: Array) -> int:
        return 9 + 3 * self.sensor_groups


def dynamics_features(x: Array, x_last: Array) -> Array:
    """The report's 9 network inputs (§2.3.1) from two INS states (22,): the NED velocity change
    ΔvN, ΔvE, ΔvD [m/s] from x_last to x, the Euler angles (roll, pitch, heading) [rad] of x and
    their changes (wrapped to ±π)."""
    a, _ = unpack(x_last)
    b, _ = unpack(x)
    e0, e1 = quat_to_euler(a.q_nb), quat_to_euler(b.q_nb)
    d = e1 - e0
    de = jnp.arctan2(jnp.sin(d), jnp.cos(d))
    return jnp.concatenate([b.v_ned - a.v_ned, e1, de])


def perturbed_prior(key: Array, model: InsModel, x_true: Array, P0: Array) -> Gaussian:
    """A simulated run's prior: mean the true state x_true (22,) moved by a draw from the
    navigation block of P0 (21, 21; its first 9 states, diagonal), with zero sensor errors
    (whose true values are the run's own draws); covariance P0."""
    dx = (jnp.linalg.cholesky(P0) @ jax.random.normal(key, (P0.shape[0],), P0.dtype)).at[9:].set(0.0)
    return Gaussian(model.retract(x_true, dx), P0)


class CalibratedInsModel(InsModel):
    """The 27-state INS of the report's self-calibration (§4.5.3): :class:`InsModel` whose
    sensor errors also hold the non-orthogonality angles (n_yx, n_zx, n_zy) of each triad,
    (b_a, k_a, b_g, k_g, n_a, n_g), 18 states (28 stored, 27 in the tangent space), estimated
    with the rest from a prior seeded by a multi-position calibration (:mod:`jaxnav.calib`).
    The angles are random constants (their ``bias_rw`` is 0); ``misalignment`` is unused."""

    sensor_groups = 6

    def _angles(self, errors):
        return errors[4], errors[5]

    def transition_cov(self, x: Array, u: InsInputs) -> Array:
        return jax.scipy.linalg.block_diag(super().transition_cov(x, u), jnp.zeros((6, 6)))


def prior_cov(grade, position: float, velocity: float, attitude: float) -> Array:
    """A diagonal prior covariance (21, 21) in the tangent space: σ of position [m], velocity
    [m/s] and attitude [rad] on each axis, and the sensor errors' σ from ``grade`` (an
    :class:`jaxnav.nav.imu.Grade`: the per-run draws' spread)."""
    g = grade
    return jnp.diag(jnp.concatenate([
        jnp.full(3, position**2), jnp.full(3, velocity**2), jnp.full(3, attitude**2),
        jnp.full(3, g.accel_bias**2), jnp.full(3, g.accel_sf**2), jnp.full(3, g.gyro_bias**2), jnp.full(3, g.gyro_sf**2),
    ]))


def _slices(nav: list[tuple[str, int]], sensor: list[tuple[str, int]]) -> dict[str, slice]:
    """Consecutive named slices of the given sizes, and ``sensor`` spanning the sensor parts."""
    out, i = {}, 0
    for name, n in nav + sensor:
        out[name] = slice(i, i + n)
        i += n
    out["sensor"] = slice(i - sum(n for _, n in sensor), i)
    return out


def pack(nav: NavState, sensor: Array) -> Array:
    """The stored state (10 + sensor errors,) from a NavState and the sensor errors (12,) or (18,)."""
    return jnp.concatenate([jnp.stack([nav.lat, nav.lon, nav.h]), nav.v_ned, nav.q_nb, sensor])


def unpack(x: Array) -> tuple[NavState, Array]:
    # One split rather than six slices: its derivative is one concatenation, not six
    # zero-padded copies of x (see vectors.components).
    lat, lon, h, v, q, sensor = jnp.split(x, [1, 2, 3, 6, 10])
    return NavState(lat[0], lon[0], h[0], v, q), sensor
