"""The time line of a real log: the IMU's steps laid out between fix epochs, and the coast
windows (GNSS withheld) a scoring protocol puts in it."""

from __future__ import annotations

import numpy as np

from .containers import ImuLog


def outages(t_fix: np.ndarray, first: float = 40.0, length: float = 15.0, gap: float = 30.0,
            margin: float = 30.0) -> list[tuple[float, float]]:
    """Coast windows (start, end] [s]: the first starts ``first`` s after the first fix, each
    lasts ``length`` s, ``gap`` s of GNSS between, the last ending ≥ ``margin`` s before the last fix."""
    out, s = [], t_fix[0] + first
    while s + length <= t_fix[-1] - margin:
        out.append((s, s + length))
        s += length + gap
    return out



def fix_segments(imu: ImuLog, t_fix: np.ndarray):
    """An IMU log laid out on the fix epochs t_fix (J+1,) [s]: increments dv, dθ (J·K, 3) and dt
    (J·K,) per step (trapezoidal from the rates, with the fix epochs as step boundaries), each
    fix-to-fix segment padded at its start with zero steps to the longest segment's length K;
    the previous increments per step (for the two-sample corrections, the last real step's,
    across padding); and K. Returns (dv, dθ, dt, dv_prev, dθ_prev, K)."""
    def rate(t):
        return (np.stack([np.interp(t, imu.t, imu.accel[:, i]) for i in range(3)], -1),
                np.stack([np.interp(t, imu.t, imu.gyro[:, i]) for i in range(3)], -1))

    segs = []
    for a, b in zip(t_fix[:-1], t_fix[1:]):
        inner = imu.t[(imu.t > a + 1e-6) & (imu.t < b - 1e-6)]
        tt = np.concatenate([[a], inner, [b]])
        f, w = rate(tt)
        dt = np.diff(tt)
        segs.append((0.5 * (f[1:] + f[:-1]) * dt[:, None], 0.5 * (w[1:] + w[:-1]) * dt[:, None], dt))
    K = max(s[2].shape[0] for s in segs)
    J = len(segs)
    dv, dth, dt, real = np.zeros((J, K, 3)), np.zeros((J, K, 3)), np.zeros((J, K)), np.zeros((J, K), bool)
    for j, (v, w, d) in enumerate(segs):
        n = d.shape[0]
        dv[j, K - n:], dth[j, K - n:], dt[j, K - n:], real[j, K - n:] = v, w, d, True
    dv, dth, dt, real = dv.reshape(-1, 3), dth.reshape(-1, 3), dt.reshape(-1), real.reshape(-1)
    # previous real increments: index of the last real step strictly before each step
    idx = np.where(real, np.arange(real.size), -1)
    last = np.maximum.accumulate(np.concatenate([[-1], idx[:-1]]))
    last = np.where(last < 0, np.argmax(real), last)
    return dv, dth, dt, dv[last], dth[last], K
