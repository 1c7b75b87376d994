"""The navigation solution of a processed log: per epoch, position, velocity and attitude with
their 1σ, and the sensor-error estimates (:class:`Solution`), from a filter's or a
smoother's moments (:func:`solution`)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..nav.attitude import quat_mul, quat_rotate, quat_to_euler, rotvec_to_quat
from ..nav.ins_model import InsModel, unpack


@dataclass(frozen=True)
class Solution:
    """One solution at N epochs. t (N,) [s, GPST as POSIX seconds]; lat, lon [rad], h [m]
    ellipsoidal (N,) of ``point`` ("antenna" or "imu"); velocity (N, 3) NED [m/s] and euler
    (N, 3) roll, pitch, heading [rad] of the body; position_cov (N, 3, 3) NED [m²],
    velocity_sigma (N, 3) [m/s], euler_sigma (N, 3) [rad]; sensor (N, 12) the estimated
    accelerometer bias [m/s²] and scale factor, gyro bias [rad/s] and scale factor (three
    each), sensor_sigma (N, 12); used (N,): a fix updated the solution at this epoch; quality
    (N,): that fix's quality (0: none); kind: "filter" or "smoother"."""

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    position_cov: np.ndarray
    velocity_sigma: np.ndarray
    euler_sigma: np.ndarray
    sensor: np.ndarray
    sensor_sigma: np.ndarray
    used: np.ndarray
    quality: np.ndarray
    kind: str
    point: str

    SENSOR_FIELDS = ("b_a", "k_a", "b_g", "k_g")  # the model's names of the columns of ``sensor``

    def __post_init__(self):
        n = self.t.shape[0]
        shapes = {"lat": (n,), "lon": (n,), "h": (n,), "velocity": (n, 3), "euler": (n, 3), "position_cov": (n, 3, 3),
                  "velocity_sigma": (n, 3), "euler_sigma": (n, 3), "sensor": (n, 12), "sensor_sigma": (n, 12),
                  "used": (n,), "quality": (n,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"Solution.{name} must have shape {shape} for {n} epochs, got {np.shape(getattr(self, name))}")

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def position_sigma(self) -> np.ndarray:
        """1σ (N, 3) north, east, down [m]."""
        return np.sqrt(np.diagonal(self.position_cov, axis1=1, axis2=2))


def _moments(model: InsModel, x, P, antenna: bool):
    """Per epoch: the point's state, its position covariance, the Euler angles and their σ."""
    zero = jnp.zeros(P.shape[0], x.dtype)
    pos = model.tangent_fields["position"]
    nav, _ = unpack(x)
    if antenna:  # retract moves the position by δp metres along NED: by the lever arm, to the antenna
        x_pt = model.retract(x, zero.at[pos].set(quat_rotate(nav.q_nb, model.lever_arm)))
        Jp = jax.jacfwd(lambda d: model.antenna_position(model.retract(x, d)))(zero)  # (3, n): attitude terms too
    else:
        x_pt, Jp = x, jnp.eye(P.shape[0], dtype=x.dtype)[pos]
    Je = jax.jacfwd(lambda psi: quat_to_euler(quat_mul(rotvec_to_quat(psi), nav.q_nb)))(jnp.zeros(3, x.dtype))
    att = model.tangent_fields["attitude"]
    e_cov = Je @ P[att, att] @ Je.T
    return x_pt, Jp @ P @ Jp.T, quat_to_euler(nav.q_nb), jnp.sqrt(jnp.clip(jnp.diag(e_cov), 0.0))


@partial(jax.jit, static_argnames="antenna")
def _all(model: InsModel, means, covs, antenna: bool):
    return jax.vmap(lambda x, P: _moments(model, x, P, antenna))(means, covs)


def solution(model: InsModel, t: np.ndarray, means, covs, used: np.ndarray, quality: np.ndarray, kind: str,
             point: str = "antenna") -> Solution:
    """A :class:`Solution` from the model's stored states means (N, n_x) and tangent covariances
    covs (N, n, n) at times t (N,); the parts are taken by the model's names
    (:attr:`~jaxnav.nav.ins_model.InsModel.state_fields`), not by position."""
    x_pt, P_pos, euler, e_sig = (np.asarray(a) for a in _all(model, jnp.asarray(means), jnp.asarray(covs),
                                                              point == "antenna"))
    means, covs = np.asarray(means), np.asarray(covs)
    sd = np.sqrt(np.clip(np.diagonal(covs, axis1=1, axis2=2), 0.0, None))
    xs, ts = model.state_fields, model.tangent_fields
    sensor = np.concatenate([means[:, xs[k]] for k in Solution.SENSOR_FIELDS], axis=1)
    sensor_sd = np.concatenate([sd[:, ts[k]] for k in Solution.SENSOR_FIELDS], axis=1)
    return Solution(np.asarray(t, float), x_pt[:, 0], x_pt[:, 1], x_pt[:, 2], means[:, xs["v_ned"]], euler,
                    P_pos, sd[:, ts["velocity"]], e_sig, sensor, sensor_sd,
                    np.asarray(used, bool), np.asarray(quality, int), kind, point)
