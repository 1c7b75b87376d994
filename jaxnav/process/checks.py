"""Plausibility checks on a user's logs before any filtering (:func:`check_logs`).

Wrong units, a wrong mount, a gap in the IMU log, a static span that is not static or outages
that leave nothing to update with all run to a confident wrong answer if nothing stops them.
Each check compares one number of the data with a limit that follows from physics and the
configured IMU errors, and a failed check raises :class:`LogCheckError`: one line naming the
file, what was seen, and the setting to change. :func:`check_logs` returns every
:class:`Check` (value, limit, passed) for the summary.

The limits, at rest over the static span of ``T`` seconds (σ: the configured prior σ of the
sensor errors, ``arw`` the gyro's white noise):

- specific force: | |f̄| − γ | ≤ 0.05 γ + 3 σ_ba (γ local gravity); without a static span the
  median |f| over the log within 25 % of γ (a vehicle's specific force averages to gravity);
- rotation rate: |ω̄| ≤ Ω + 20 σ_bg + 5 arw/√T (Ω Earth rate), and for gyros that see Earth
  rate (Ω − 5 σ_bg − 5 arw/√T > Ω/2) also at least that;
- gravity along the body's down axis after the mount rotation: tilt ≤ ``max_tilt_deg``;
- IMU sampling: no interval longer than ``max_imu_gap`` (default max(0.1 s, 10 median Δt));
- a configured ``static_seconds``: the GNSS speed over it below 0.5 m/s plus 3 σ of the speed;
- every configured outage holds a fix, and some fix after the first stays in use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..io.containers import Fixes, ImuLog
from ..nav import earth
from ..nav.imu import GRADES
from .config import ProcessConfig

MOVING_SPEED = 0.5  # [m/s] above this (plus the speed's 3σ) a span is not static


@dataclass(frozen=True)
class Check:
    """One check: its name, the value seen and the limits [low, high] (None: no limit on that
    side) in ``unit``, whether it passed, and the one-line message if it did not."""

    name: str
    value: float
    low: float | None
    high: float | None
    unit: str
    passed: bool
    message: str = ""

    def summary(self) -> dict:
        """Plain values for a JSON report (non-finite numbers as None)."""
        def num(v):
            return None if v is None or not math.isfinite(v) else float(v)

        return {"name": self.name, "value": num(self.value), "low": num(self.low), "high": num(self.high),
                "unit": self.unit, "passed": bool(self.passed), **({"message": self.message} if self.message else {})}


class LogCheckError(ValueError):
    """A log failed a plausibility check; ``checks`` holds them all (the failed ones first in the message)."""

    def __init__(self, checks: list[Check]):
        self.checks = checks
        super().__init__("; ".join(c.message for c in checks if not c.passed))


def _check(name: str, value: float, low: float | None, high: float | None, unit: str, message: str) -> Check:
    ok = (low is None or value >= low) and (high is None or value <= high) and math.isfinite(value)
    return Check(name, float(value), low, high, unit, ok, "" if ok else message)


def fixes_in_log(imu: ImuLog, fixes: Fixes) -> Fixes:
    """The fixes the pipeline uses: those at least 0.5 s inside the IMU log."""
    return fixes.between(imu.t[0] + 0.5, imu.t[-1] - 0.5)


def _unit_settings(cfg: ProcessConfig) -> tuple[str, str]:
    """The settings that give the IMU's units: rates or increments, by the configured columns."""
    if "dvx" in cfg.imu_format.columns:
        return "imu_format.dv_unit", "imu_format.dtheta_unit"
    return "imu_format.accel_unit", "imu_format.gyro_unit"


def check_logs(imu: ImuLog, fixes: Fixes, cfg: ProcessConfig, span: tuple[float, float] | None,
               speed: np.ndarray, speed_sigma: np.ndarray, imu_name: str = "IMU log",
               gnss_name: str = "GNSS fixes") -> list[Check]:
    """Every check of the module docstring on ``imu`` (body axes, GNSS time) and ``fixes`` (those
    inside the log), with the static span ``span`` [s] (None: none found), the GNSS horizontal
    speed (M,) [m/s] at the fixes and its 1σ (M,). Raises :class:`LogCheckError` if any fails;
    returns them all otherwise."""
    checks = _imu_checks(imu, fixes, cfg, span, imu_name)
    checks += _schedule_checks(fixes, cfg, span, speed, speed_sigma, gnss_name)
    if not all(c.passed for c in checks):
        raise LogCheckError(checks)
    return checks


def _imu_checks(imu: ImuLog, fixes: Fixes, cfg: ProcessConfig, span, name: str) -> list[Check]:
    accel_unit, gyro_unit = _unit_settings(cfg)
    u = cfg.imu_format
    dt = np.diff(imu.t)
    gap_limit = cfg.max_imu_gap if cfg.max_imu_gap is not None else max(0.1, 10.0 * float(np.median(dt)))
    i = int(np.argmax(dt))
    out = [_check("imu_gap", float(dt[i]), None, gap_limit, "s",
                  f"{name}: a gap of {dt[i]:.3g} s in the IMU samples at t = {imu.t[i]:.3f} s (limit {gap_limit:.3g} s): "
                  "the INS would integrate across it; split the log there or raise max_imu_gap")]
    gamma = float(earth.gravity(np.asarray(fixes.lat[0]), np.asarray(fixes.h[0])))
    sab, _, sbg, _ = cfg.sensor_sigmas()
    rest = None
    if span is not None:
        rest = (imu.t >= span[0]) & (imu.t <= span[1])
        rest = rest if rest.sum() >= 10 else None
    if rest is not None:
        f = imu.accel[rest].mean(0)
        tol = 0.05 * gamma + 3.0 * sab
        where = f"at rest over [{span[0] - fixes.t[0]:.0f}, {span[1] - fixes.t[0]:.0f}] s after the first fix"
        out.append(_check("accel_norm_at_rest", float(np.linalg.norm(f)), gamma - tol, gamma + tol, "m/s^2",
                          f"{name}: {accel_unit} looks wrong: |f| = {np.linalg.norm(f):.4g} m/s² {where}, where local "
                          f"gravity is {gamma:.4f} m/s² (±{tol:.2g}); {accel_unit} is {getattr(u, accel_unit.split('.')[1])!r}"))
        out += _gyro_checks(imu.gyro[rest].mean(0), float(span[1] - span[0]), cfg, sbg, name, gyro_unit, where)
    else:
        f = imu.accel.mean(0)
        med = float(np.median(np.linalg.norm(imu.accel, axis=1)))
        out.append(_check("accel_norm_median", med, 0.75 * gamma, 1.25 * gamma, "m/s^2",
                          f"{name}: {accel_unit} looks wrong: the median |f| over the log is {med:.4g} m/s², where "
                          f"local gravity is {gamma:.4f} m/s² (±25 %); {accel_unit} is "
                          f"{getattr(u, accel_unit.split('.')[1])!r}"))
    tilt = math.degrees(math.acos(np.clip(-f[2] / max(np.linalg.norm(f), 1e-300), -1.0, 1.0)))
    axis = "xyz"[int(np.argmax(np.abs(f)))]
    sign = "-" if f[int(np.argmax(np.abs(f)))] > 0 else "+"
    out.append(_check("gravity_tilt", tilt, None, cfg.max_tilt_deg, "deg",
                      f"{name}: mount_deg looks wrong: after mount_deg = {tuple(cfg.mount_deg)} gravity points "
                      f"{tilt:.0f}° from the body's down axis (down is along {sign}{axis}; limit max_tilt_deg = "
                      f"{cfg.max_tilt_deg:g}°)"))
    return out


def _gyro_checks(w: np.ndarray, T: float, cfg: ProcessConfig, sbg: float, name: str, gyro_unit: str,
                 where: str) -> list[Check]:
    arw = cfg.arw if cfg.arw is not None else (GRADES[cfg.grade].arw if cfg.grade else 0.0)
    noise = 5.0 * arw / math.sqrt(max(T, 1e-9))
    high = earth.OMEGA_IE + 20.0 * sbg + noise
    low = earth.OMEGA_IE - 5.0 * sbg - noise
    low = low if low > 0.5 * earth.OMEGA_IE else None  # only gyros that see Earth rate
    norm = float(np.linalg.norm(w))
    unit = getattr(cfg.imu_format, gyro_unit.split(".")[1])
    return [_check("gyro_norm_at_rest", norm, low, high, "rad/s",
                   f"{name}: {gyro_unit} looks wrong: |ω| = {norm:.3g} rad/s {where}, where Earth rate is "
                   f"{earth.OMEGA_IE:.3g} rad/s and the limits for this gyro are "
                   f"{'' if low is None else f'{low:.3g} to '}{high:.3g} rad/s; {gyro_unit} is {unit!r}")]


def _schedule_checks(fixes: Fixes, cfg: ProcessConfig, span, speed: np.ndarray, speed_sigma: np.ndarray,
                     name: str) -> list[Check]:
    out = []
    t0, t_end = float(fixes.t[0]), float(fixes.t[-1])
    if cfg.static_seconds is not None and span is not None:
        sel = (fixes.t >= span[0]) & (fixes.t <= span[1])
        if sel.any():
            j = int(np.flatnonzero(sel)[np.argmax(speed[sel])])
            limit = MOVING_SPEED + 3.0 * float(np.nanmedian(np.where(np.isfinite(speed_sigma[sel]), speed_sigma[sel], 0.0)))
            out.append(_check("static_span_speed", float(speed[j]), None, limit, "m/s",
                              f"{name}: static_seconds = {cfg.static_seconds:g} s includes motion: the GNSS speed reaches "
                              f"{speed[j]:.2f} m/s at {fixes.t[j] - t0:.1f} s after the first fix (limit {limit:.2g} m/s); "
                              "shorten static_seconds or leave it out to detect the span"))
    if not isinstance(cfg.outages, str):
        rel = fixes.t - t0
        for a, b in cfg.outages:
            n = int(((rel > a) & (rel <= b)).sum())
            out.append(_check(f"outage_{a:g}_{b:g}_fixes", n, 1, None, "fixes",
                              f"{name}: the outage ({a:g}, {b:g}] s holds no fix: the fixes inside the IMU log lie 0 "
                              f"to {t_end - t0:.1f} s after the first; outages are seconds after the first fix"))
        used = np.ones(len(rel), bool)
        used[0] = False  # the first fix is the prior
        for a, b in cfg.outages:
            used &= ~((rel > a) & (rel <= b))
        out.append(_check("fixes_in_use", int(used.sum()), 1, None, "fixes",
                          f"{name}: the outages withhold every fix after the first: nothing to update with or to score "
                          "against; shorten the outages"))
    return out
