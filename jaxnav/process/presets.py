"""Starting points for users of the navigation peers: each tool's conventions as
:class:`~jaxnav.process.ProcessConfig` settings, so that a first ``jaxnav process`` run sets the
problem up as that tool did (``jaxnav preset`` writes them as TOML).

- **KF-GINS** (i2Nav-WHU, C++): :func:`from_kf_gins` reads its YAML configuration. It updates with
  GNSS positions only (no velocity, no constraints), propagates the covariance at every IMU
  step, and outputs the IMU's position; its file layouts are the IMU's increments
  ``t dθ(3) [rad] dv(3) [m/s]`` and the fixes ``t lat lon [°] h [m] σN σE σD [m]``, both
  whitespace-separated without a header. Its biases and scale factors are first-order
  Gauss-Markov processes of σ and one correlation time τ; jaxnav's are random walks: the walk
  of density σ√(2/τ) has the same driving noise (the two agree over times short against τ), and
  jaxnav's scale factors are constants, so the scale factors' Gauss-Markov noise is dropped.
- **pyins** (``pyins.filters.run_feedback_filter``): :data:`PYINS` — an error-state EKF fed
  back into the strapdown solution, biases as random walks (the same model as jaxnav's), the
  scale factors not estimated unless asked, no motion constraints, the covariance propagated
  every 0.1 s (jaxnav propagates it at the fixes or at every IMU step; ``covariance_rate =
  "imu"`` is the closer). Its inputs are SI, as jaxnav's.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

from ..nav.imu import DEG
from .config import GnssFormat, ImuFormat, ProcessConfig

MGAL = 1e-5  # m/s²
PPM = 1e-6
# Scale factors jaxnav cannot leave out: a σ this small keeps them at zero.
NOT_ESTIMATED = 1e-9

KF_GINS_FORMATS = dict(
    imu_format=ImuFormat(columns=("t", "dthx", "dthy", "dthz", "dvx", "dvy", "dvz"), delimiter="", header=0),
    gnss_format=GnssFormat(format="csv", columns=("t", "lat", "lon", "h", "sdn", "sde", "sdd"), delimiter="",
                           header=0))
KF_GINS = dict(use_velocity=False, nhc_sigma=None, zupt_sigma=None, covariance_rate="imu", output_point="imu",
               **KF_GINS_FORMATS)
PYINS = dict(accel_sf_sigma=NOT_ESTIMATED, gyro_sf_sigma=NOT_ESTIMATED, nhc_sigma=None, zupt_sigma=None,
             covariance_rate="imu")

# KF-GINS keys that have no jaxnav setting: jaxnav takes them from the data.
_FROM_DATA = {"imupath", "gnsspath", "outputpath", "imudatalen", "imudatarate", "starttime", "endtime", "initpos",
              "initvel", "initposstd", "initvelstd"}


def _triple(table: dict, key: str, scale: float = 1.0) -> tuple[float, float, float]:
    v = table[key]
    if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(isinstance(x, (int, float)) for x in v)):
        raise ValueError(f"KF-GINS setting {key} must be three numbers, got {v!r}")
    return tuple(float(x) * scale for x in v)


def from_kf_gins(path: str | Path, **overrides) -> ProcessConfig:
    """A :class:`ProcessConfig` with KF-GINS's conventions (module doc) and the settings of its
    YAML configuration file ``path``, in jaxnav's units:

    - ``imunoise``: ``arw`` [°/√h], ``vrw`` [m/s/√h] → arw, vrw (the largest axis: jaxnav takes
      one density per sensor triad); ``gbstd`` [°/h], ``abstd`` [mGal] with ``corrtime`` [h]
      → the bias random walks σ√(2/τ) and, unless ``initbgstd`` / ``initbastd`` give them, the
      bias priors σ; ``gsstd``, ``asstd`` [ppm] (or ``initsgstd``, ``initsastd``) → the scale
      factors' prior σ;
    - ``initatt`` [°] → the given initial attitude (KF-GINS's at its ``starttime``, jaxnav's at the
      first fix: the same where the vehicle stands still in between); ``initattstd`` [°] → the
      tilt and heading σ;
    - ``antlever`` [m, IMU axes forward-right-down] → the antenna's lever arm, the IMU at the
      body origin with its axes the body's.

    The files, the time span, the initial position and velocity and their σ come from the data
    (jaxnav starts at the first fix); non-zero initial biases are not carried over (a warning
    says so). ``overrides``: further settings (the data's own formats, outages, …).
    """
    import yaml

    try:
        table = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML ({e})") from None
    if not isinstance(table, dict) or not isinstance(table.get("imunoise"), dict):
        raise ValueError(f"{path}: not a KF-GINS configuration (no imunoise table)")
    noise = table["imunoise"]
    missing = [k for k in ("arw", "vrw", "gbstd", "abstd", "gsstd", "asstd", "corrtime") if k not in noise]
    if missing:
        raise ValueError(f"KF-GINS imunoise lacks {', '.join(missing)}")
    tau_h = noise["corrtime"]
    if not (isinstance(tau_h, (int, float)) and math.isfinite(tau_h) and tau_h > 0):
        raise ValueError(f"KF-GINS imunoise.corrtime must be a positive number of hours, got {tau_h!r}")
    walk = math.sqrt(2.0 / (tau_h * 3600.0))
    gb, ab = max(_triple(noise, "gbstd", DEG / 3600.0)), max(_triple(noise, "abstd", MGAL))
    init = lambda key, fallback, scale: max(_triple(table, key, scale)) if key in table else fallback  # noqa: E731
    biases = [k for k in ("initgyrbias", "initaccbias", "initgyrscale", "initaccscale")
              if k in table and any(_triple(table, k))]
    if biases:
        warnings.warn(f"KF-GINS {', '.join(biases)} not carried over: jaxnav starts its sensor errors at zero",
                      stacklevel=2)
    settings = dict(
        KF_GINS,
        noise_from="static",  # overridden: vrw and arw given
        arw=max(_triple(noise, "arw", DEG / 60.0)), vrw=max(_triple(noise, "vrw", 1.0 / 60.0)),
        gyro_bias_sigma=init("initbgstd", gb, DEG / 3600.0), accel_bias_sigma=init("initbastd", ab, MGAL),
        gyro_sf_sigma=init("initsgstd", max(_triple(noise, "gsstd", PPM)), PPM),
        accel_sf_sigma=init("initsastd", max(_triple(noise, "asstd", PPM)), PPM),
        gyro_bias_rw=gb * walk, accel_bias_rw=ab * walk,
        antenna_lever_arm=_triple(table, "antlever") if "antlever" in table else (0.0, 0.0, 0.0),
    )
    if "initatt" in table:
        settings.update(alignment="given", initial_attitude_deg=_triple(table, "initatt"))
    if "initattstd" in table:
        roll, pitch, yaw = _triple(table, "initattstd")
        settings.update(heading_sigma_deg=yaw, init_sigma=(*ProcessConfig.init_sigma[:2], max(roll, pitch)))
    unknown = set(table) - _FROM_DATA - {"imunoise", "initatt", "initattstd", "antlever", "initbgstd", "initbastd",
                                         "initsgstd", "initsastd", "initgyrbias", "initaccbias", "initgyrscale",
                                         "initaccscale"}
    if unknown:
        warnings.warn(f"KF-GINS settings without a jaxnav counterpart, ignored: {', '.join(sorted(unknown))}",
                      stacklevel=2)
    return ProcessConfig(**{**settings, **overrides})


def pyins_config(**overrides) -> ProcessConfig:
    """A :class:`ProcessConfig` with pyins' ``run_feedback_filter`` conventions (:data:`PYINS`);
    ``overrides``: further settings (the noise, the data's formats, …)."""
    return ProcessConfig(**{**PYINS, **overrides})
