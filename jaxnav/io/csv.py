"""Delimited-text IMU and GNSS logs with configurable columns and units.

``columns`` names each field of a line in order; the names a reader uses are listed in its
docstring and other names (e.g. ``"_"``) are ignored. Units are given per quantity and
converted to SI once; an unknown unit or a missing required column is an error naming the
argument, a malformed line one naming the file and line.
"""

from __future__ import annotations

import math
import numpy as np

from ..nav.imu import DEG, G0
from .containers import Fixes, ImuLog
from .errors import DataError
from .rtklib import TimeTag
from .text import check_times, integers, non_negative, read_numeric

ACCEL_UNITS = {"g": G0, "m/s^2": 1.0, "m/s2": 1.0, "mg": 1e-3 * G0}
GYRO_UNITS = {"rad/s": 1.0, "deg/s": DEG, "deg/h": DEG / 3600}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
ANGLE_UNITS = {"deg": DEG, "rad": 1.0}
DV_UNITS = {"m/s": 1.0, "ft/s": 0.3048}

# The raw logs of the rtklibexplorer GNSS_IMU data (../shared/data/rtklib-drive-walk).
RTKLIB_EXPLORER_IMU = {"columns": ("ax", "ay", "az", "gx", "gy", "gz", "t"), "accel_unit": "g",
                       "gyro_unit": "deg/s", "time_unit": "ms"}


def _unit(table: dict, unit: str, arg: str) -> float:
    if unit not in table:
        raise ValueError(f"{arg} must be one of {sorted(table)}, got {unit!r}")
    return table[unit]


def _index(columns, required, optional=()) -> dict:
    cols = list(columns)
    for name in set(cols) - {"_"}:
        if cols.count(name) > 1:
            raise ValueError(f"columns names {name!r} twice")
    missing = [n for n in required if n not in cols]
    if missing:
        raise ValueError(f"columns must name {missing} (got {cols})")
    return {n: cols.index(n) for n in (*required, *optional) if n in cols}


def read_imu_csv(path, columns=RTKLIB_EXPLORER_IMU["columns"], accel_unit: str = "m/s^2", gyro_unit: str = "rad/s",
                 time_unit: str = "s", delimiter: str | None = ",", header: int = 0, skip_first: int = 0,
                 skip_last: int = 0, time_tag: TimeTag | None = None, time_offset: float = 0.0,
                 dv_unit: str = "m/s", dtheta_unit: str = "rad") -> ImuLog:
    """Read IMU samples: columns t and either rates ax, ay, az [accel_unit], gx, gy, gz
    [gyro_unit] or increments dvx, dvy, dvz [dv_unit] and dthx, dthy, dthz [dtheta_unit] over
    the interval ending at each stamp (kept exact: an :class:`ImuLog` of mean rates; the first
    row only starts the clock, its increment is dropped).

    time_unit: of the t column ('s', 'ms', 'us', 'ns'). header: lines to skip first.
    skip_first, skip_last: records to drop (e.g. lines cut off when logging started or
    stopped), reported in the summary. time_tag: an RTKLIB :class:`TimeTag` mapping the
    logger's clock onto GPST (:meth:`TimeTag.to_gpst`); time_offset [s] is added after it
    (the IMU's stamp latency, negated). Times must strictly increase.
    For the rtklibexplorer raw logs: ``read_imu_csv(path, **RTKLIB_EXPLORER_IMU, skip_first=1,
    skip_last=1, time_tag=read_tag(path + '.tag'))``.
    """
    increments = "dvx" in columns or "dthx" in columns
    if increments:
        names = ("t", "dvx", "dvy", "dvz", "dthx", "dthy", "dthz")
        a_s, g_s = _unit(DV_UNITS, dv_unit, "dv_unit"), _unit(ANGLE_UNITS, dtheta_unit, "dtheta_unit")
    else:
        names = ("t", "ax", "ay", "az", "gx", "gy", "gz")
        a_s, g_s = _unit(ACCEL_UNITS, accel_unit, "accel_unit"), _unit(GYRO_UNITS, gyro_unit, "gyro_unit")
    t_s = _unit(TIME_UNITS, time_unit, "time_unit")
    idx = _index(columns, names)
    v, lines, summary = read_numeric(path, len(columns), [idx[n] for n in names], names, delimiter, header=header,
                                     skip_first=skip_first, skip_last=skip_last)
    t = v[:, 0] * t_s
    check_times(path, t, lines)
    if time_tag is not None:
        try:
            time_tag.check_covers(t[-1] - t[0])
        except ValueError as e:  # the tag does not fit this log: say which file
            raise DataError(path, 0, str(e)) from None
        t = time_tag.to_gpst(v[:, 0])
    t = t + time_offset
    if not increments:
        return ImuLog(t, v[:, 1:4] * a_s, v[:, 4:7] * g_s, summary)
    if len(t) < 2:
        raise DataError(path, 0, "an increment log needs at least two records")
    dt = np.diff(t)[:, None]
    rates = [np.concatenate([r[:1], r]) for r in (v[1:, 1:4] * a_s / dt, v[1:, 4:7] * g_s / dt)]
    return ImuLog(t, *rates, summary, sampling="mean")  # the first row (interval unknown) repeats the second


def read_fixes_csv(path, columns=("t", "lat", "lon", "h"), angle_unit: str = "deg", time_unit: str = "s",
                   delimiter: str | None = ",", header: int = 1) -> Fixes:
    """Read position fixes: columns t, lat, lon [angle_unit], h [m] ellipsoidal; optional
    sdn, sde, sdd [m] (1σ north/east/down), q (quality), vn, ve, vd [m/s], sdvn, sdve, sdvd
    [m/s]. header: lines
    to skip first (default 1, a title line)."""
    a_s, t_s = _unit(ANGLE_UNITS, angle_unit, "angle_unit"), _unit(TIME_UNITS, time_unit, "time_unit")
    idx = _index(columns, ("t", "lat", "lon", "h"), ("sdn", "sde", "sdd", "q", "vn", "ve", "vd", "sdvn", "sdve", "sdvd"))
    present = list(idx)
    vals, lines, summary = read_numeric(path, len(columns), [idx[n] for n in present], present, delimiter, header=header)
    v = dict(zip(present, vals.T))
    t = v["t"] * t_s
    check_times(path, t, lines)
    n = t.shape[0]
    sds = [k for k in ("sdn", "sde", "sdd", "sdvn", "sdve", "sdvd") if k in v]
    non_negative(path, np.stack([v[k] for k in sds], -1) if sds else np.zeros((n, 0)), lines, sds)
    quality = integers(path, v["q"], lines, "q (quality)") if "q" in v else np.zeros(n, int)
    col = lambda k: v.get(k, np.full(n, math.nan))  # noqa: E731
    lat = v["lat"] * a_s
    if np.any(np.abs(lat) > math.pi / 2):
        raise DataError(path, int(lines[int(np.argmax(np.abs(lat) > math.pi / 2))]), f"latitude beyond ±90° (angle_unit {angle_unit!r}?)")
    return Fixes(t, lat, v["lon"] * a_s, v["h"], np.stack([col("sdn"), col("sde"), col("sdd")], -1),
                 quality, np.stack([col("vn"), col("ve"), col("vd")], -1),
                 np.stack([col("sdvn"), col("sdve"), col("sdvd")], -1), summary)


__all__ = ["ACCEL_UNITS", "DV_UNITS", "GYRO_UNITS", "RTKLIB_EXPLORER_IMU", "TIME_UNITS", "read_fixes_csv", "read_imu_csv"]
