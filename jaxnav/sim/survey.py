"""A simulated vehicle survey written as the plain files a user would bring (:func:`write_logs`):
an IMU log and GNSS fixes as CSV, and the truth beside them, to try the processing pipeline
(``jaxnav process``) where the answer is known."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..nav.attitude import quat_rotate
from ..nav.earth import radii
from ..nav.imu import DEG, GRADES, Increments, corrupt
from .path import PathBuilder
from .scenarios import Scenario, _scenario

GPST0 = 1_750_000_000.0  # the files' first time stamp [s, GPST as POSIX seconds]: 2025-06-15


def vehicle_survey(static: float = 30.0, blocks: int = 2, side: float = 150.0, speed: float = 8.0,
                   rate: float = 100.0, lat: float = 40.0, lon: float = -105.0, h: float = 1600.0,
                   heading: float = 30.0) -> Scenario:
    """A land vehicle parked for ``static`` [s], driving off (5 s to ``speed`` [m/s]), then
    ``blocks`` laps of a square block of ``side`` [m] (right turns of 90° over 20 m), braking
    (5 s) and parked for 5 s, starting at ``lat``, ``lon`` [deg], ``h`` [m] heading
    ``heading`` [deg]; IMU at ``rate`` [Hz]."""
    b = PathBuilder(1.0 / rate, heading * DEG).stop(static).accelerate(speed, 5.0)
    for _ in range(4 * blocks):
        b.straight(side - 20.0, speed).turn(np.pi / 2, speed, 20.0)
    return _scenario("vehicle_survey", b.accelerate(0.0, 5.0).stop(5.0), lat, lon, h)


def write_logs(folder, sc: Scenario, grade: str = "HG1700", key=None, fix_rate: float = 1.0,
               fix_sigma=(0.02, 0.02, 0.04), velocity_sigma: float = 0.03, antenna=(0.5, 0.0, -1.2),
               increments: bool = False) -> dict:
    """Write ``imu.csv`` (header ``t,ax,ay,az,gx,gy,gz``: specific force [m/s²] and rate [rad/s]
    at each stamp, or with ``increments`` ``t,dvx,dvy,dvz,dthx,dthy,dthz`` over the interval
    ending at each stamp), ``gnss.csv`` (``t,lat,lon,h,sdn,sde,sdd,vn,ve,vd,sdvn,sdve,sdvd``: the
    antenna at ``antenna`` [m, body axes from the IMU] at ``fix_rate`` [Hz] with white errors of
    σ ``fix_sigma`` north/east/down [m] and ``velocity_sigma`` [m/s]; degrees) and
    ``truth.csv`` (``t,lat,lon,h,vn,ve,vd,roll,pitch,heading`` of the IMU, degrees) into
    ``folder``; the IMU corrupted by ``grade``'s errors and noise drawn with ``key``. Returns
    the paths and the IMU errors drawn."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    key = jax.random.PRNGKey(0) if key is None else key
    k_imu, k_fix = jax.random.split(key)
    tr = sc.truth
    t = GPST0 + np.asarray(tr.t)
    dt = np.asarray(sc.imu.dt)
    if increments:  # exact increments; the first stamp starts the clock (its increment, unknown, written as 0)
        meas, err = corrupt(k_imu, sc.imu, GRADES[grade])
        cols = "t,dvx,dvy,dvz,dthx,dthy,dthz"
        a, w = (np.vstack([np.zeros(3), np.asarray(x)]) for x in (meas.dv, meas.dtheta))
    else:  # rates sampled at the stamps (true rate: the mean of the adjacent intervals'), noise per sample
        mean = [np.asarray(x) / dt[:, None] for x in (sc.imu.dv, sc.imu.dtheta)]
        at = [np.vstack([m[:1], 0.5 * (m[1:] + m[:-1]), m[-1:]]) for m in mean]
        d = np.concatenate([dt, dt[-1:]])
        meas, err = corrupt(k_imu, Increments(jnp.asarray(d), jnp.asarray(at[0] * d[:, None]),
                                              jnp.asarray(at[1] * d[:, None])), GRADES[grade])
        cols = "t,ax,ay,az,gx,gy,gz"
        a, w = np.asarray(meas.dv) / d[:, None], np.asarray(meas.dtheta) / d[:, None]
    np.savetxt(folder / "imu.csv", np.column_stack([t, a, w]), delimiter=",", header=cols, comments="", fmt="%.17g")
    step = round(1.0 / (fix_rate * float(sc.imu.dt[0])))
    k = np.arange(0, len(t), step)
    ant = np.asarray(jax.vmap(lambda q: quat_rotate(q, jnp.asarray(antenna, jnp.float64)))(tr.q_nb[k]))
    M, N = (np.asarray(r) for r in radii(tr.lat[k]))
    lat, lon, hh = np.asarray(tr.lat[k]), np.asarray(tr.lon[k]), np.asarray(tr.h[k])
    noise = np.asarray(jax.random.normal(k_fix, (len(k), 6), jnp.float64))
    sig = np.asarray(fix_sigma, float)
    d = ant + noise[:, :3] * sig
    lat_a = lat + d[:, 0] / (M + hh)
    lon_a = lon + d[:, 1] / ((N + hh) * np.cos(lat))
    h_a = hh - d[:, 2]
    # the antenna's velocity: the IMU's plus ω × ℓ (ω from the true increments around each fix)
    v = np.asarray(tr.v_ned[k]) + noise[:, 3:] * velocity_sigma
    j = np.clip(k - 1, 0, len(dt) - 1)
    rate = np.asarray(sc.imu.dtheta)[j] / dt[j, None]
    lever_v = np.asarray(jax.vmap(lambda q, r: quat_rotate(q, jnp.cross(r, jnp.asarray(antenna, jnp.float64))))(
        tr.q_nb[k], jnp.asarray(rate)))
    v = v + lever_v
    gnss = np.column_stack([t[k], lat_a / DEG, lon_a / DEG, h_a, np.tile(sig, (len(k), 1)), v,
                            np.full((len(k), 3), velocity_sigma)])
    np.savetxt(folder / "gnss.csv", gnss, delimiter=",", header="t,lat,lon,h,sdn,sde,sdd,vn,ve,vd,sdvn,sdve,sdvd",
               comments="", fmt="%.17g")
    truth = np.column_stack([t, np.asarray(tr.lat) / DEG, np.asarray(tr.lon) / DEG, np.asarray(tr.h),
                             np.asarray(tr.v_ned), np.asarray(tr.euler) / DEG])
    np.savetxt(folder / "truth.csv", truth, delimiter=",", header="t,lat,lon,h,vn,ve,vd,roll,pitch,heading",
               comments="", fmt="%.17g")
    return {"imu": folder / "imu.csv", "gnss": folder / "gnss.csv", "truth": folder / "truth.csv", "errors": err}
