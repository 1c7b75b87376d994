"""The processing pipeline's settings: frozen dataclasses, read from and written to TOML.

A TOML file holds the :class:`ProcessConfig` fields at the top level and the two file layouts
in tables ``[imu_format]`` (:class:`ImuFormat`) and ``[gnss_format]`` (:class:`GnssFormat`);
a key the dataclass does not have is an error naming it, as is a value of the wrong type.
Angles are in degrees, distances in metres, times in seconds (the names say so where a
unit could be mistaken). TOML has no null: a setting left out takes its default, and every
setting whose value may be "none" defaults to it.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from ..io.csv import ACCEL_UNITS, ANGLE_UNITS, DV_UNITS, GYRO_UNITS, TIME_UNITS
from ..nav.imu import DEG, G0, GRADES

FILTERS = ("EKF", "UKF")
ALIGNMENTS = ("auto", "given", "gyrocompass", "course", "track", "in-motion")
NOISE_SOURCES = ("auto", "grade", "static", "allan")


@dataclass(frozen=True)
class ImuFormat:
    """How the IMU file is laid out (:func:`jaxnav.io.read_imu_csv`): ``columns`` names each
    field in order, ``t`` and either the rates ``ax ay az gx gy gz`` or the increments
    ``dvx dvy dvz dthx dthy dthz`` (``_`` skips a field); units of each; ``delimiter`` (""
    splits on whitespace); ``header`` lines to skip; records to drop at either end;
    ``time_tag``: an RTKLIB ``.tag`` file mapping the logger's clock to GPST (relative paths
    are taken beside the IMU file)."""

    columns: tuple[str, ...] = ("t", "ax", "ay", "az", "gx", "gy", "gz")
    time_unit: str = "s"
    accel_unit: str = "m/s^2"
    gyro_unit: str = "rad/s"
    dv_unit: str = "m/s"
    dtheta_unit: str = "rad"
    delimiter: str = ","
    header: int = 1
    skip_first: int = 0
    skip_last: int = 0
    time_tag: str | None = None

    def __post_init__(self):
        _choice("imu_format.time_unit", self.time_unit, TIME_UNITS)
        _choice("imu_format.accel_unit", self.accel_unit, ACCEL_UNITS)
        _choice("imu_format.gyro_unit", self.gyro_unit, GYRO_UNITS)
        _choice("imu_format.dv_unit", self.dv_unit, DV_UNITS)
        _choice("imu_format.dtheta_unit", self.dtheta_unit, ANGLE_UNITS)
        for name in ("header", "skip_first", "skip_last"):
            if getattr(self, name) < 0:
                raise ValueError(f"imu_format.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class GnssFormat:
    """How the GNSS file is laid out: ``format`` "pos" (RTKLIB solution), "csv"
    (:func:`jaxnav.io.read_fixes_csv` with ``columns``, ``angle_unit``, ``time_unit``,
    ``delimiter``, ``header``) or "auto" (by the file's extension); ``qualities``: keep only
    fixes of these RTKLIB qualities (empty: all)."""

    format: str = "auto"
    columns: tuple[str, ...] = ("t", "lat", "lon", "h", "sdn", "sde", "sdd")
    angle_unit: str = "deg"
    time_unit: str = "s"
    delimiter: str = ","
    header: int = 1
    qualities: tuple[int, ...] = ()

    def __post_init__(self):
        _choice("gnss_format.format", self.format, ("auto", "pos", "csv"))
        _choice("gnss_format.angle_unit", self.angle_unit, ANGLE_UNITS)
        _choice("gnss_format.time_unit", self.time_unit, TIME_UNITS)


@dataclass(frozen=True)
class ProcessConfig:
    """Everything :func:`jaxnav.process.process` needs besides the data. The defaults suit a
    MEMS IMU on a land vehicle with an RTK receiver (the bundled drive's unit).

    IMU errors:
        grade: a name in :data:`jaxnav.nav.imu.GRADES` ("HG1700", "LN-100", …): its white-noise
            densities and the prior σ of its biases and scale factors; None: a MEMS unit
            (the σ fields below).
        noise_from: where the white-noise densities come from: "grade", "static" (the sample
            variance over the static span, which includes vibration), "allan" (the white terms of
            an Allan fit over it) or "auto" ("grade" with a grade, else "static");
            vrw [m/s/√s], arw [rad/√s] override it when given.
        accel_bias_sigma [m/s²], accel_sf_sigma, gyro_bias_sigma [rad/s], gyro_sf_sigma: the prior
            σ of the sensor errors (None: the grade's, else the MEMS defaults 0.02 g, 1e-5,
            0.05 °/s, 1e-5); accel_bias_rw [m/s²/√s], gyro_bias_rw [rad/s/√s]: their random
            walks (None: 7 µg/√s and 3.8e-5 °/s/√s, the drive unit's; with a grade, a tenth of
            the bias σ per √h).
        tune: fit vrw, arw and the two bias walks to the log's own fixes by maximum likelihood,
            starting from the values above, and process with them (:mod:`jaxnav.process.tune`;
            the fit, with standard errors, goes into the summary).
    Geometry (body axes forward-right-down):
        mount_deg: (roll, pitch, yaw) of the sensor axes in the body (see
            :func:`jaxnav.nav.alignment.mount_dcm`); imu_lever_arm, antenna_lever_arm: the IMU's
            and the antenna's offsets from the body origin [m]; time_offset [s]: added to the IMU
            stamps (a stamp latency, negated).
    IMU samples:
        imu_lowpass_hz: (accelerometer, gyro) cut-offs [Hz] of a zero-phase low-pass applied to
            the samples as read (:meth:`jaxnav.io.ImuLog.lowpass`; None: off). A vehicle's
            vibration (an idling engine) otherwise enters the parked span's noise densities and
            the integration; GNSS_IMU's converter filters the drive at 10 Hz. Measured on the
            drive (``benchmarks/peers_navigation.py``): it shortens the coasts without the
            non-holonomic constraint and lengthens them with it.
    Alignment:
        alignment: "auto" (the method with the smallest predicted heading σ the data allow, see
            :mod:`jaxnav.process.align`), "given" (initial_attitude_deg), "gyrocompass", "course"
            (GNSS velocities), "track" (the positions' course) or "in-motion" (a large heading σ);
        initial_attitude_deg: (roll, pitch, heading); static_seconds: the initial static span
            (None: detected from the GNSS speed); moving_speed [m/s]: a course is trusted above
            it; heading_sigma_deg: the prior heading σ (None: the alignment's own prediction);
            in_motion_heading_sigma_deg: the σ of the fallback; init_sigma: prior σ of position
            [m], velocity [m/s] and tilt [deg].
    Filter:
        filter: "EKF" or "UKF"; smoother: also the RTS (EKF) or unscented RTS (UKF) smoother;
        covariance_rate: "epochs" (the covariance propagated once per output epoch, the
        mean at every IMU step: :class:`~jaxnav.core.held.BlockExtended` for the EKF, sigma
        points through each epoch for the UKF) or "imu" (at every IMU step).
    Measurements and constraints:
        fix_sigma_floor [m], velocity_sigma_floor [m/s]: floors of the fixes' own σ (a fix
            without σ gets the floor); use_velocity: update with the fixes' velocities where
            they have them; nhc_sigma [m/s]: the non-holonomic constraint (the body origin
            neither slides sideways nor leaves the road) at every fix epoch, outages included,
            where the yaw rate is below nhc_max_rate_deg [°/s] (None: off); zupt_sigma [m/s]:
            zero-velocity updates at the fix epochs whose preceding interval the IMU shows at
            rest (gyro norm below zupt_gyro_deg [°/s], accelerometer-norm spread below
            zupt_accel [m/s²]) unless the fix there moves faster than zupt_speed [m/s] (None:
            off). In an outage the IMU decides alone, and to an IMU a ride at constant velocity
            without vibration looks parked: set the thresholds below the ride's vibration.
    Checks before filtering (:mod:`jaxnav.process.checks`):
        max_imu_gap [s]: the longest interval between IMU samples accepted (None: max(0.1 s,
            10 median intervals)); max_tilt_deg: the largest angle between gravity and the
            body's down axis at rest, after the mount rotation.
    Scoring and output:
        outages: windows (start, end] [s after the first fix] whose fixes are withheld, or
            "protocol" (15 s coasts every 45 s, :func:`jaxnav.io.timeline.outages`);
        output_rate: "fixes" (the fix epochs), "imu" (every IMU sample) or a rate [Hz];
        output_point: "antenna" or "imu": the point whose position the solution gives.
    """

    grade: str | None = None
    noise_from: str = "auto"
    vrw: float | None = None
    arw: float | None = None
    accel_bias_sigma: float | None = None
    accel_sf_sigma: float | None = None
    gyro_bias_sigma: float | None = None
    gyro_sf_sigma: float | None = None
    accel_bias_rw: float | None = None
    gyro_bias_rw: float | None = None
    tune: bool = False
    mount_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    imu_lever_arm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    antenna_lever_arm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    time_offset: float = 0.0
    imu_lowpass_hz: tuple[float, float] | None = None
    alignment: str = "auto"
    initial_attitude_deg: tuple[float, float, float] | None = None
    static_seconds: float | None = None
    moving_speed: float = 3.0
    heading_sigma_deg: float | None = None
    in_motion_heading_sigma_deg: float = 30.0
    init_sigma: tuple[float, float, float] = (0.02, 0.05, 1.0)
    filter: str = "EKF"
    smoother: bool = True
    covariance_rate: str = "epochs"
    fix_sigma_floor: float = 0.005
    use_velocity: bool = True
    velocity_sigma_floor: float = 0.01
    nhc_sigma: float | None = None
    nhc_max_rate_deg: float = 10.0
    zupt_sigma: float | None = None
    zupt_gyro_deg: float = 0.5
    zupt_accel: float = 0.3
    zupt_speed: float = 0.2
    max_imu_gap: float | None = None
    max_tilt_deg: float = 30.0
    outages: str | tuple[tuple[float, float], ...] = ()
    output_rate: str | float = "fixes"
    output_point: str = "antenna"
    imu_format: ImuFormat = field(default_factory=ImuFormat)
    gnss_format: GnssFormat = field(default_factory=GnssFormat)

    def __post_init__(self):
        if self.grade is not None and self.grade not in GRADES:
            raise ValueError(f"grade must be one of {sorted(GRADES)} or left out, got {self.grade!r}")
        _choice("noise_from", self.noise_from, NOISE_SOURCES)
        if self.noise_from == "grade" and self.grade is None:
            raise ValueError("noise_from='grade' needs a grade")
        _choice("alignment", self.alignment, ALIGNMENTS)
        if self.alignment == "given" and self.initial_attitude_deg is None:
            raise ValueError("alignment='given' needs initial_attitude_deg = [roll, pitch, heading]")
        _choice("filter", self.filter, FILTERS)
        _choice("covariance_rate", self.covariance_rate, ("epochs", "imu"))
        _choice("output_point", self.output_point, ("antenna", "imu"))
        for name in ("vrw", "arw", "accel_bias_sigma", "accel_sf_sigma", "gyro_bias_sigma", "gyro_sf_sigma",
                     "accel_bias_rw", "gyro_bias_rw", "static_seconds", "heading_sigma_deg"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0 or left out, got {v!r}")
        for name in ("nhc_sigma", "zupt_sigma", "max_imu_gap"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number or left out, got {v!r}")
        for name in ("moving_speed", "in_motion_heading_sigma_deg", "fix_sigma_floor", "velocity_sigma_floor",
                     "nhc_max_rate_deg", "zupt_gyro_deg", "zupt_accel", "zupt_speed", "max_tilt_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if self.imu_lowpass_hz is not None and (len(self.imu_lowpass_hz) != 2 or any(
                not (math.isfinite(h) and h > 0) for h in self.imu_lowpass_hz)):
            raise ValueError(f"imu_lowpass_hz must be two cut-offs > 0 [Hz] (accelerometer, gyro) or left out, got "
                             f"{self.imu_lowpass_hz!r}")
        if any(not (math.isfinite(s) and s > 0) for s in self.init_sigma):
            raise ValueError(f"init_sigma must be three numbers > 0 (position m, velocity m/s, tilt deg), "
                             f"got {self.init_sigma!r}")
        if isinstance(self.outages, str):
            if self.outages != "protocol":
                raise ValueError(f"outages must be 'protocol' (15 s coasts every 45 s) or a list of [start, end] windows "
                                 f"in seconds after the first fix (e.g. outages = [[100, 130]]), got {self.outages!r}")
        elif any(not (len(w) == 2 and w[0] < w[1]) for w in self.outages):
            raise ValueError(f"outages must be 'protocol' or a list of [start, end] with start < end, got {self.outages!r}")
        if isinstance(self.output_rate, str):
            if self.output_rate not in ("fixes", "imu"):
                raise ValueError(f"output_rate must be 'fixes', 'imu' or a rate in Hz given as a number (output_rate = "
                                 f"10, not \"10\"), got {self.output_rate!r}")
        elif not (math.isfinite(self.output_rate) and self.output_rate > 0):
            raise ValueError(f"output_rate must be 'fixes', 'imu' or a rate > 0 [Hz], got {self.output_rate!r}")

    # What the settings resolve to (the grade's figures where a setting is left out).
    def sensor_sigmas(self) -> tuple[float, float, float, float]:
        """Prior σ of (accelerometer bias [m/s²], its scale factor, gyro bias [rad/s], its scale factor)."""
        g = GRADES.get(self.grade)
        own = (self.accel_bias_sigma, self.accel_sf_sigma, self.gyro_bias_sigma, self.gyro_sf_sigma)
        fallback = (g.accel_bias, g.accel_sf, g.gyro_bias, g.gyro_sf) if g else (0.02 * G0, 1e-5, 0.05 * DEG, 1e-5)
        return tuple(float(o if o is not None else f) for o, f in zip(own, fallback))

    def bias_walks(self) -> tuple[float, float]:
        """Random-walk densities of the accelerometer and gyro biases [per √s]."""
        if self.grade is None:
            fallback = (7e-6 * G0, 3.8e-5 * DEG)
        else:
            s = self.sensor_sigmas()
            fallback = (0.1 * s[0] / 60.0, 0.1 * s[2] / 60.0)  # a tenth of the σ per √h
        return (float(self.accel_bias_rw if self.accel_bias_rw is not None else fallback[0]),
                float(self.gyro_bias_rw if self.gyro_bias_rw is not None else fallback[1]))

    def replace(self, **changes) -> "ProcessConfig":
        """A copy with some settings changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _choice(name: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {sorted(allowed)}, got {value!r}")


def _coerce(cls, table: dict, where: str):
    """A dataclass from a TOML table: unknown keys and wrong types are errors naming the key."""
    hints = typing.get_type_hints(cls)
    known = {f.name for f in fields(cls)}
    out = {}
    for key, value in table.items():
        name = f"{where}{key}"
        if key not in known:
            raise ValueError(f"unknown setting {name!r} (known: {', '.join(sorted(known))})")
        hint = hints[key]
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                raise ValueError(f"{name} must be a table [{key}]")
            out[key] = _coerce(hint, value, f"{key}.")
        else:
            out[key] = _convert(value, hint, name)
    return cls(**out)


def _convert(value, hint, name: str):
    """value as the annotation hint says (TOML arrays become tuples, integers floats)."""
    options = typing.get_args(hint) if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union \
        else (hint,)
    for opt in options:
        origin = typing.get_origin(opt)
        if opt is type(None):
            continue
        if origin is tuple and isinstance(value, list):
            args = typing.get_args(opt)
            inner = args[0] if len(args) == 2 and args[1] is Ellipsis else None
            if inner is None and len(args) != len(value):
                continue
            try:
                return tuple(_convert(v, inner if inner is not None else a, f"{name}[{i}]")
                             for i, (v, a) in enumerate(zip(value, [inner] * len(value) if inner else args)))
            except ValueError:
                continue
        if opt is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if opt in (int, str, bool) and type(value) is opt:
            return value
    raise ValueError(f"{name} has the wrong type: {value!r} (expected {_describe(hint)})")


def _describe(hint) -> str:
    return str(hint).replace("typing.", "").replace("NoneType", "left out")


def load_config(path) -> ProcessConfig:
    """A :class:`ProcessConfig` from a TOML file (layout in the module docstring)."""
    path = Path(path)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML ({e})") from None
    try:
        return _coerce(ProcessConfig, table, "")
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


def dumps(config: ProcessConfig) -> str:
    """The config as TOML text that :func:`load_config` reads back to an equal config (settings
    that are left out, None, are omitted)."""
    def line(key, value):
        return f"{key} = {_toml_value(value)}"

    top, tables = [], []
    for f in fields(config):
        v = getattr(config, f.name)
        if v is None:
            continue
        if dataclasses.is_dataclass(v):
            tables.append(f"\n[{f.name}]")
            tables += [line(g.name, getattr(v, g.name)) for g in fields(v) if getattr(v, g.name) is not None]
        else:
            top.append(line(f.name, v))
    return "\n".join(top + tables) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):  # numpy's repr would write np.float64(…)
        return repr(float(v)) if math.isfinite(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def save_config(config: ProcessConfig, path) -> None:
    """Write the config as TOML (see :func:`dumps`)."""
    Path(path).write_text(dumps(config), encoding="utf-8")
