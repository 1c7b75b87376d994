"""Writers for a navigation solution (:class:`jaxnav.process.Solution`): CSV, RTKLIB ``.pos``
(read by rtkplot, pos2kml and :func:`jaxnav.io.read_pos`), GeoJSON and KML of the track.

Times are GPST counted as POSIX seconds, as the readers give them.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .rtklib import GPS_EPOCH, WEEK

RAD = 180.0 / np.pi

AXES, NED = ("x", "y", "z"), ("n", "e", "d")

# The CSV's fields, each a group of column names and the solution's values for them (N, len(names)):
# the header and the rows come from this one list, so they cannot disagree.
_FIELDS = (
    (("t",), lambda s: s.t),
    (("lat_deg", "lon_deg"), lambda s: np.column_stack([s.lat, s.lon]) * RAD),
    (("h",), lambda s: s.h),
    (tuple(f"v{a}" for a in NED), lambda s: s.velocity),
    (("roll_deg", "pitch_deg", "heading_deg"), lambda s: s.euler * RAD),
    (tuple(f"sd_{a}" for a in NED), lambda s: s.position_sigma),
    (tuple(f"sd_v{a}" for a in NED), lambda s: s.velocity_sigma),
    (("sd_roll_deg", "sd_pitch_deg", "sd_heading_deg"), lambda s: s.euler_sigma * RAD),
    (tuple(f"{g}_{a}" for g in ("ba", "ka", "bg", "kg") for a in AXES), lambda s: s.sensor),
    (tuple(f"sd_{g}_{a}" for g in ("ba", "ka", "bg", "kg") for a in AXES), lambda s: s.sensor_sigma),
    (("fix_used",), lambda s: s.used.astype(float)),
    (("quality",), lambda s: s.quality.astype(float)),
)
CSV_COLUMNS = tuple(name for names, _ in _FIELDS for name in names)


def solution_table(sol) -> np.ndarray:
    """The solution as a table (N, len(CSV_COLUMNS)): degrees for angles, SI otherwise (biases
    in m/s² and rad/s); a field whose width differs from its names is an error, not a shift."""
    parts = []
    for names, values in _FIELDS:
        v = np.asarray(values(sol), float).reshape(len(sol), -1)
        if v.shape[1] != len(names):
            raise ValueError(f"the solution gives {v.shape[1]} values for the {len(names)} columns {', '.join(names)}")
        parts.append(v)
    return np.hstack(parts)


def write_csv(sol, path) -> None:
    """One line per epoch, columns :data:`CSV_COLUMNS` with a header line; full float precision
    (``%.17g``), so reading it back gives the solution's numbers."""
    np.savetxt(path, solution_table(sol), delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.17g")


def _sqvar(c: np.ndarray) -> np.ndarray:
    """RTKLIB's signed square root of a covariance."""
    return np.sign(c) * np.sqrt(np.abs(c))


def gpst_string(t: float) -> str:
    """'YYYY/MM/DD HH:MM:SS.SSS' of GPST t (POSIX-style seconds), rounded to the millisecond."""
    ms = int(round(t * 1000.0))
    return time.strftime("%Y/%m/%d %H:%M:%S", time.gmtime(ms // 1000)) + f".{ms % 1000:03d}"


def write_pos(sol, path, program: str = "jaxnav", time_format: str = "calendar", dead_reckoned_quality: int = 5) -> None:
    """An RTKLIB ``.pos`` solution file (lat/lon/height, 24 columns with velocities), as RTKLIB's
    outsol writes it: the header block of ``%`` lines ending with the column names, then per
    epoch GPST (``calendar`` 'YYYY/MM/DD HH:MM:SS.SSS' or ``week`` 'WWWW SSSSSS.SSS'),
    latitude and longitude [deg] (9 decimals, 0.1 mm), height [m] (4 decimals), Q, ns, sdn sde
    sdu sdne sdeu sdun [m] (signed square roots of the ENU covariance, 4 decimals), age, ratio,
    vn ve vu [m/s] (5 decimals) and their σ terms.

    Q and ns: RTKLIB has no code for an INS solution; an epoch where a fix updated the solution
    gets that fix's Q, an epoch dead-reckoned by the INS ``dead_reckoned_quality`` (5, single:
    rtkplot's weakest position quality); ns is 0 (not known here)."""
    if time_format not in ("calendar", "week"):
        raise ValueError(f"time_format must be 'calendar' or 'week', got {time_format!r}")
    P = sol.position_cov
    enu = np.array([1, 0, 2])  # NED → ENU: east, north, −down
    sign = np.array([1.0, 1.0, -1.0])
    Penu = P[:, enu][:, :, enu] * (sign[:, None] * sign[None, :])  # rows/cols reordered to (e, n, u)
    sd = np.sqrt(np.diagonal(Penu, axis1=1, axis2=2))  # e, n, u
    q = np.where(sol.used, sol.quality, dead_reckoned_quality)
    first, last = (gpst_string(sol.t[0]), gpst_string(sol.t[-1])) if len(sol) else ("", "")
    tcol = "%  GPST                  latitude(deg) longitude(deg)  height(m)" if time_format == "calendar" else \
        "%  GPST                latitude(deg) longitude(deg)  height(m)"
    head = [f"% program   : {program}", f"% obs start : {first} GPST", f"% obs end   : {last} GPST",
            f"% solution  : {sol.kind} ({sol.point}), INS/GNSS",
            "% pos mode  : INS/GNSS loosely coupled (Q=5 where dead-reckoned)", "%",
            "% (lat/lon/height=WGS84/ellipsoidal,Q=1:fix,2:float,3:sbas,4:dgps,5:single,6:ppp,ns=# of satellites)",
            tcol + "   Q  ns   sdn(m)   sde(m)   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio    vn(m/s)    "
            "ve(m/s)    vu(m/s)      sdvn     sdve     sdvu    sdvne    sdveu    sdvun"]
    lines = []
    for i in range(len(sol)):  # RTKLIB's outpos: fields separated by one space, these widths
        if time_format == "calendar":
            ts = gpst_string(sol.t[i])
        else:
            s = round(float(sol.t[i]) - GPS_EPOCH, 3)
            ts = f"{int(s // WEEK):4d} {s % WEEK:10.3f}"
        lines.append(" ".join([
            ts, f"{sol.lat[i] * RAD:14.9f}", f"{sol.lon[i] * RAD:14.9f}", f"{sol.h[i]:10.4f}", f"{q[i]:3d}", f"{0:3d}",
            f"{sd[i, 1]:8.4f}", f"{sd[i, 0]:8.4f}", f"{sd[i, 2]:8.4f}", f"{_sqvar(Penu[i, 1, 0]):8.4f}",
            f"{_sqvar(Penu[i, 0, 2]):8.4f}", f"{_sqvar(Penu[i, 2, 1]):8.4f}", f"{0.0:6.2f}", f"{0.0:6.1f}",
            f"{sol.velocity[i, 0]:10.5f}", f"{sol.velocity[i, 1]:10.5f}", f"{-sol.velocity[i, 2]:10.5f}",
            f"{sol.velocity_sigma[i, 0]:9.5f}", f"{sol.velocity_sigma[i, 1]:8.5f}", f"{sol.velocity_sigma[i, 2]:8.5f}",
            f"{0.0:8.5f}", f"{0.0:8.5f}", f"{0.0:8.5f}"]))
    Path(path).write_text("\n".join(head + lines) + "\n", encoding="ascii")


def write_geojson(sol, path, every: int = 1) -> None:
    """The track as a GeoJSON FeatureCollection: one LineString (lon, lat, h) of every
    ``every``-th epoch, with the kind, the point and the start and end times as properties."""
    k = slice(None, None, max(int(every), 1))
    coords = np.column_stack([sol.lon[k] * RAD, sol.lat[k] * RAD, sol.h[k]])
    feature = {"type": "Feature", "geometry": {"type": "LineString", "coordinates": np.round(coords, 9).tolist()},
               "properties": {"name": f"jaxnav {sol.kind}", "point": sol.point, "start_gpst": gpst_string(sol.t[0]),
                              "end_gpst": gpst_string(sol.t[-1]), "epochs": int(coords.shape[0])}}
    Path(path).write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}), encoding="utf-8")


def write_kml(sol, path, every: int = 1, color: str = "ff0000ff") -> None:
    """The track as a KML LineString (lon,lat,h of every ``every``-th epoch, heights as
    absolute altitudes), line colour ``color`` (aabbggrr, KML's order)."""
    k = slice(None, None, max(int(every), 1))
    pts = " ".join(f"{lo:.9f},{la:.9f},{h:.4f}" for lo, la, h in zip(sol.lon[k] * RAD, sol.lat[k] * RAD, sol.h[k]))
    kml = f"""<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2">
<Document>
<name>jaxnav {sol.kind}</name>
<Style id="track"><LineStyle><color>{color}</color><width>2</width></LineStyle></Style>
<Placemark>
<name>{sol.kind} ({sol.point}) {gpst_string(sol.t[0])} to {gpst_string(sol.t[-1])} GPST</name>
<styleUrl>#track</styleUrl>
<LineString><altitudeMode>absolute</altitudeMode><coordinates>{pts}</coordinates></LineString>
</Placemark>
</Document>
</kml>
"""
    Path(path).write_text(kml, encoding="utf-8")


__all__ = ["CSV_COLUMNS", "gpst_string", "solution_table", "write_csv", "write_geojson", "write_kml", "write_pos"]
