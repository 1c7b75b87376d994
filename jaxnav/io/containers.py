"""Host-side containers of real logs: IMU samples and position fixes on one clock.

They hold numpy arrays (I/O happens before tracing); :meth:`ImuLog.increments` and the
:class:`Fixes` fields feed the filters. Times are seconds on the GNSS clock (GPST counted as
POSIX seconds, as RTKLIB writes it), so IMU samples and fixes compare directly.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ..nav.imu import Increments
from .errors import ReadSummary


class _Series:
    """Row selection shared by the containers: every array field has the records on its first axis."""

    def __len__(self) -> int:
        return self.t.shape[0]

    def select(self, keep: np.ndarray):
        """The records where the boolean mask ``keep`` (N,) is true."""
        k = np.asarray(keep, bool)
        return replace(self, **{f.name: getattr(self, f.name)[k] for f in fields(self)
                                if isinstance(getattr(self, f.name), np.ndarray)})

    def between(self, t0: float, t1: float):
        """The records with t0 ≤ t ≤ t1."""
        return self.select((self.t >= t0) & (self.t <= t1))


@dataclass(frozen=True)
class ImuLog(_Series):
    """IMU samples: t (N,) [s], accel (N, 3) specific force [m/s²], gyro (N, 3) angular rate
    [rad/s], in the sensor's axes until :meth:`rotated`; summary: what the reader kept.

    sampling: ``"rate"``, instantaneous rates sampled at t (integrated trapezoidally), or
    ``"mean"``, each row the mean rate over the interval ending at its stamp (Δv/Δt, Δθ/Δt of
    an IMU that outputs increments; integrated exactly, piecewise constant; the first row's
    interval lies before the log and is not used)."""

    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    summary: ReadSummary | None = None
    sampling: str = "rate"

    def __post_init__(self):
        if self.sampling not in ("rate", "mean"):
            raise ValueError(f"sampling must be 'rate' or 'mean', got {self.sampling!r}")

    def rotated(self, C_bs: np.ndarray) -> "ImuLog":
        """The samples in body axes, given the sensor-to-body rotation matrix C_bs (3, 3)."""
        C = np.asarray(C_bs, float)
        return replace(self, accel=self.accel @ C.T, gyro=self.gyro @ C.T)

    def shifted(self, offset: float) -> "ImuLog":
        """Time stamps moved by offset [s] (e.g. −0.125 for stamps that lag the clock)."""
        return replace(self, t=self.t + offset)

    def lowpass(self, accel_hz: float | None = None, gyro_hz: float | None = None, order: int = 4) -> "ImuLog":
        """Zero-phase Butterworth low-pass (forward and backward, so no delay) of the accelerometer
        and gyro samples at the given cut-offs [Hz] (None: leave as is), designed for the median
        sample rate. Vibration above the motion's band (an idling engine) otherwise enters the
        integration as noise and, aliased, as spurious rotation."""
        from scipy.signal import butter, sosfiltfilt

        fs = 1.0 / float(np.median(np.diff(self.t)))
        out = {}
        for name, hz in (("accel", accel_hz), ("gyro", gyro_hz)):
            if hz is not None:
                if not 0 < hz < fs / 2:
                    raise ValueError(f"{name}_hz must lie in (0, {fs / 2:.1f}) Hz (half the sample rate), got {hz}")
                out[name] = sosfiltfilt(butter(order, hz, fs=fs, output="sos"), getattr(self, name), axis=0)
        return replace(self, **out)

    def increments(self) -> Increments:
        """Increments over the N−1 actual sample intervals (irregular Δt kept as measured):
        trapezoidal Δv = (f_k + f_{k+1}) Δt / 2, Δθ = (ω_k + ω_{k+1}) Δt / 2 for rates; the
        logged increments f_{k+1} Δt, ω_{k+1} Δt for mean rates."""
        dt = np.diff(self.t)
        if self.sampling == "mean":
            return Increments(dt, self.accel[1:] * dt[:, None], self.gyro[1:] * dt[:, None])
        dv = 0.5 * (self.accel[1:] + self.accel[:-1]) * dt[:, None]
        dth = 0.5 * (self.gyro[1:] + self.gyro[:-1]) * dt[:, None]
        return Increments(dt, dv, dth)

    def mean_rates(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean specific force and rate (n, 3) each over the n intervals between the boundaries
        t (n+1,) [s] inside the log, none of which may contain a stamp of the log: exact for the
        log's own interpolant (the trapezoid of the interpolated rates for piecewise linear
        rates; the row whose interval holds it for mean rates)."""
        t = np.asarray(t, float)
        if self.sampling == "mean":
            k = np.clip(np.searchsorted(self.t, 0.5 * (t[1:] + t[:-1])), 1, len(self.t) - 1)
            return self.accel[k], self.gyro[k]
        out = []
        for x in (self.accel, self.gyro):
            r = np.stack([np.interp(t, self.t, x[:, i]) for i in range(3)], -1)
            out.append(0.5 * (r[1:] + r[:-1]))
        return out[0], out[1]


@dataclass(frozen=True)
class Fixes(_Series):
    """Position fixes: t (M,) [s]; lat, lon [rad], h [m] ellipsoidal (M,); sigma (M, 3) 1σ
    north/east/down [m] (NaN where the source gives none); quality (M,) int (RTKLIB: 1 fixed,
    2 float, …; 0 unknown); velocity (M, 3) north/east/down [m/s] and velocity_sigma (M, 3)
    its 1σ [m/s] (NaN where absent);
    summary: what the reader kept; cross (M, 3) the covariances [m²] north-east, east-down and
    down-north of the position (RTKLIB's sdne, sdeu, sdun), or None where the source gives none."""

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    h: np.ndarray
    sigma: np.ndarray
    quality: np.ndarray
    velocity: np.ndarray
    velocity_sigma: np.ndarray
    summary: ReadSummary | None = None
    cross: np.ndarray | None = None

    def covariance(self) -> np.ndarray:
        """The position covariance (M, 3, 3) NED [m²]: the σ² on the diagonal, the cross terms
        where known (else 0)."""
        P = np.zeros((len(self), 3, 3))
        i = np.arange(3)
        P[:, i, i] = self.sigma**2
        if self.cross is not None:
            for c, (a, b) in enumerate(((0, 1), (1, 2), (2, 0))):
                P[:, a, b] = P[:, b, a] = self.cross[:, c]
        return P
