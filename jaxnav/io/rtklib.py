"""RTKLIB formats: ``.pos`` position solutions and ``.tag`` time-tag files.

- ``.pos``: ``%`` comment lines, then per epoch: GPST date and time (or GPS week and time of
  week), latitude and longitude in
  decimal degrees, ellipsoidal height [m], quality Q (1 fix, 2 float, 3 SBAS, 4 DGPS, 5
  single, 6 PPP), satellites, sdn sde sdu sdne sdeu sdun [m], age [s], ratio, and optionally
  vn ve vu [m/s, north-east-up] with their six σ terms (15 or 24 fields). Solutions written
  in other forms (ECEF, degrees-minutes-seconds, UTC) are rejected, not misread.
- ``.tag`` (little endian): a 60-byte text header starting ``TIMETAG``, uint32 tick_f, uint32
  GPST whole seconds (calendar GPS time as POSIX seconds), float64 fraction: the time of the
  first record; then (uint32 tick [ms], uint32 file position) per record.
"""

from __future__ import annotations

import calendar
import datetime
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..nav.imu import DEG
from .containers import Fixes
from .errors import DataError
from .text import check_times, integers, non_negative, numbers, read_rows

_HEADER = 60


@dataclass(frozen=True)
class TimeTag:
    """An RTKLIB time tag: start [s, GPST as POSIX seconds] of the first record, its ticks [ms]
    (n,) and the logged file positions (n,)."""

    start: float
    ticks: np.ndarray
    positions: np.ndarray

    @property
    def duration(self) -> float:
        """Seconds from the first to the last tick."""
        return float(self.ticks[-1] - self.ticks[0]) / 1000.0

    def check_covers(self, span: float, tolerance: float = 1e-3) -> None:
        """Refuse a tag that does not cover a log whose clock spans ``span`` seconds (cut
        short, or another log's), which would stretch every time: the tag's last tick must
        match the span to ``tolerance`` (relative; default 1e-3, beyond clock-rate differences:
        the bundled logs differ by 1.4e-4 and 2.9e-4). A cut smaller than that cannot be told
        from the clocks' rate difference."""
        ratio = float(self.ticks[-1]) / 1000.0 / span
        if abs(ratio - 1.0) > tolerance:
            raise ValueError(f"the time tag covers {self.ticks[-1] / 1000.0:.3f} s but the log's clock spans "
                             f"{span:.3f} s (relative difference {ratio - 1:+.2e}, tolerance {tolerance:g}): the tag "
                             "is truncated or belongs to another log")

    def to_gpst(self, clock: np.ndarray) -> np.ndarray:
        """Map a logger's own clock readings (n,) onto GPST as RTKLIB's converter does: a
        linear stretch putting the first reading at ``start`` and the last at start + the
        tag's last tick / 1000 (the two clocks' rates differ by a few 1e-4)."""
        c = np.asarray(clock, float)
        span = c[-1] - c[0]
        if span <= 0:
            raise ValueError("clock readings must increase from the first to the last")
        return self.start + (c - c[0]) * (float(self.ticks[-1]) / 1000.0) / span


def read_tag(path) -> TimeTag:
    """Read an RTKLIB ``.tag`` file (layout in the module doc). A truncated record, fewer than
    two records or backward ticks are errors; whether the tag belongs to (all of) a log is
    checked where it meets the log (:meth:`TimeTag.check_covers`)."""
    path = Path(path)
    b = path.read_bytes()
    if len(b) < _HEADER + 16 or not b.startswith(b"TIMETAG"):
        raise DataError(path, 0, "not an RTKLIB time-tag file (no 'TIMETAG' header)")
    if (len(b) - _HEADER - 16) % 8:
        raise DataError(path, 0, f"truncated: {len(b) - _HEADER - 16} record bytes is not a multiple of 8")
    _tick_f, sec = struct.unpack_from("<II", b, _HEADER)
    (frac,) = struct.unpack_from("<d", b, _HEADER + 8)
    rec = np.frombuffer(b, "<u4", offset=_HEADER + 16).reshape(-1, 2).astype(np.int64)
    if rec.shape[0] < 2:
        raise DataError(path, 0, "fewer than two records")
    if np.any(np.diff(rec[:, 0]) < 0):
        raise DataError(path, 0, f"ticks go backwards at record {int(np.argmax(np.diff(rec[:, 0]) < 0)) + 1}")
    return TimeTag(sec + frac, rec[:, 0], rec[:, 1])


GPS_EPOCH = calendar.timegm((1980, 1, 6, 0, 0, 0))  # GPS week 0 as POSIX seconds
WEEK = 604800.0


def _epoch_seconds(path, rows, line_numbers) -> np.ndarray:
    t = np.empty(len(rows))
    if "/" not in rows[0][0]:  # GPS week and time of week
        for i, r in enumerate(rows):
            try:
                week, tow = int(r[0]), float(r[1])
                if week < 0 or not 0.0 <= tow < WEEK:
                    raise ValueError
            except ValueError:
                raise DataError(path, int(line_numbers[i]), f"bad GPS week/time of week {r[0]!r} {r[1]!r} "
                                "(want WWWW SSSSSS.sss, 0 <= tow < 604800)") from None
            t[i] = GPS_EPOCH + week * WEEK + tow
        return t
    for i, r in enumerate(rows):
        try:
            y, mo, d = (int(v) for v in r[0].split("/"))
            hh, mm, ss = r[1].split(":")
            sec = float(ss)
            if not 0.0 <= sec < 60.0:  # GPST has no leap seconds
                raise ValueError
            # datetime refuses impossible dates and clock times (month 13, 25:61, Feb 30).
            t[i] = calendar.timegm(datetime.datetime(y, mo, d, int(hh), int(mm)).timetuple()) + sec
        except ValueError:
            raise DataError(path, int(line_numbers[i]), f"bad date/time {r[0]!r} {r[1]!r} (want YYYY/MM/DD HH:MM:SS.sss)") \
                from None
    return t


def read_pos(path, qualities: tuple[int, ...] | None = None) -> Fixes:
    """Read an RTKLIB ``.pos`` solution into :class:`~jaxnav.io.Fixes` (velocity NED).

    qualities: keep only epochs whose Q is listed (e.g. ``(1,)`` fixed only); the others are
    listed in the summary. Duplicated or backward times, non-numbers and NaN are errors.
    """
    path = Path(path)
    head = []
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        for ln in f:
            if not ln.startswith("%"):
                break
            head.append(ln)
    text = "".join(head)
    if "x-ecef" in text or "e-baseline" in text:
        raise DataError(path, 0, "ECEF or ENU-baseline solution; write the .pos as latitude/longitude/height")
    if "latitude(d'\")" in text:
        raise DataError(path, 0, "latitude in degrees-minutes-seconds; write the .pos in decimal degrees")
    if "UTC" in text.split("latitude")[0] or "JST" in text:
        raise DataError(path, 0, "times are not GPST; write the .pos with GPST times")
    rows, lines, summary = read_rows(path, (15, 24), delimiter=None, comment="%")
    t = _epoch_seconds(path, rows, lines)
    ncol = len(rows[0])
    if any(len(r) != ncol for r in rows):
        i = next(i for i, r in enumerate(rows) if len(r) != ncol)
        raise DataError(path, int(lines[i]), f"{len(rows[i])} fields where the file has {ncol}")
    names = ["latitude", "longitude", "height", "Q", "ns", "sdn", "sde", "sdu"]
    vals = numbers(path, rows, lines, range(2, 10), names)
    vel = (numbers(path, rows, lines, range(15, 21), ["vn", "ve", "vu", "sdvn", "sdve", "sdvu"]) if ncol == 24
           else np.full((len(rows), 6), np.nan))
    check_times(path, t, lines, "epoch time")
    quality = integers(path, vals[:, 3], lines, "Q (quality)", lo=1)
    integers(path, vals[:, 4], lines, "ns (satellites)")
    non_negative(path, vals[:, 5:8], lines, names[5:8])
    if ncol == 24:
        non_negative(path, vel[:, 3:], lines, ["sdvn", "sdve", "sdvu"])
    if np.any(np.abs(vals[:, 0]) > 90) or np.any(np.abs(vals[:, 1]) > 360):
        i = int(np.argmax((np.abs(vals[:, 0]) > 90) | (np.abs(vals[:, 1]) > 360)))
        raise DataError(path, int(lines[i]), "latitude/longitude out of range (not decimal degrees?)")
    # sdne, sdeu, sdun are signed square roots of the ENU covariances; NED: P_ed = −P_eu, P_dn = −P_un
    sq = numbers(path, rows, lines, range(10, 13), ["sdne", "sdeu", "sdun"])
    cross = np.sign(sq) * sq**2 * np.array([1.0, -1.0, -1.0])
    fixes = Fixes(t, vals[:, 0] * DEG, vals[:, 1] * DEG, vals[:, 2], vals[:, 5:8].copy(), quality,
                  vel[:, :3] * np.array([1.0, 1.0, -1.0]), vel[:, 3:].copy(), summary, cross)
    if qualities is not None:
        keep = np.isin(fixes.quality, qualities)
        summary.skipped += [(int(n), f"quality {q} not in {tuple(qualities)}")
                            for n, q in zip(lines[~keep], fixes.quality[~keep])]
        summary.kept = int(keep.sum())
        fixes = fixes.select(keep)
    return fixes
