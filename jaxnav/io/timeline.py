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
    """An IMU log laid out on the epochs t_fix (J+1,) [s] (strictly increasing, inside the log):
    increments dv, dθ (J·K, 3) and dt (J·K,) per step (exact for the log's interpolant, see
    :meth:`ImuLog.mean_rates`, with the epochs as step boundaries), each epoch-to-epoch segment
    padded at its start with zero steps to the longest segment's length K; the previous
    increments per step (for the two-sample corrections, the last real step's, across
    padding); and K. Returns (dv, dθ, dt, dv_prev, dθ_prev, K)."""
    t_fix = np.asarray(t_fix, float)
    inner = imu.t[(imu.t > t_fix[0]) & (imu.t < t_fix[-1])]
    j = np.clip(np.searchsorted(t_fix, inner), 1, len(t_fix) - 1)
    inner = inner[np.minimum(np.abs(inner - t_fix[j - 1]), np.abs(inner - t_fix[j])) > 1e-6]  # a stamp at an epoch
    tt = np.sort(np.concatenate([t_fix, inner]))
    f, w = imu.mean_rates(tt)
    step_dt = np.diff(tt)
    seg = np.searchsorted(t_fix, tt[:-1], side="right") - 1  # the segment of each step
    J = len(t_fix) - 1
    counts = np.bincount(seg, minlength=J)
    K = int(counts.max())
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    flat = seg * K + (np.arange(seg.size) - starts[seg]) + (K - counts[seg])  # real steps at each segment's end
    dv, dth, dt, real = np.zeros((J * K, 3)), np.zeros((J * K, 3)), np.zeros(J * K), np.zeros(J * K, bool)
    dv[flat], dth[flat], dt[flat], real[flat] = f * step_dt[:, None], w * step_dt[:, None], step_dt, True
    # previous real increments: index of the last real step strictly before each step
    idx = np.where(real, np.arange(real.size), -1)
    last = np.maximum.accumulate(np.concatenate([[-1], idx[:-1]]))
    last = np.where(last < 0, np.argmax(real), last)
    return dv, dth, dt, dv[last], dth[last], K
