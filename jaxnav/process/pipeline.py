"""Your own logs in, a trajectory out: read, align, filter, smooth, score (:func:`process`).

    imu, fixes = read_logs("imu.csv", "rover.pos", config)
    out = process(imu, fixes, config)
    write_pos(out.smoother, "rover_ins.pos")

The filter is causal (what a real-time system would have had); the smoother uses the whole
log. Fixes withheld by ``config.outages`` score both: the error at each withheld fix is what a
GNSS outage of that length would have cost.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import jax
import numpy as np

from .. import io
from ..core.held import BlockExtended
from ..core.interval import interval, interval_data
from ..core.linearization import Unscented
from ..core.metrics import coast_scores
from ..core.results import FilterResult
from ..filters.gaussian import FILTERS, gaussian_filter
from ..smoothers.rts import gaussian_smoother
from .checks import Check, check_logs
from .config import ProcessConfig
from .layout import Layout, build, motion, mount_rotation
from .solution import Solution, solution


def read_logs(imu_path, gnss_path, config: ProcessConfig = ProcessConfig()) -> tuple[io.ImuLog, io.Fixes]:
    """The IMU log rotated into body axes with the time offset applied, and the fixes, read as
    ``config.imu_format`` and ``config.gnss_format`` say."""
    f = config.imu_format
    tag = None
    if f.time_tag is not None:
        tag_path = Path(f.time_tag)
        tag = io.read_tag(tag_path if tag_path.is_absolute() else Path(imu_path).parent / tag_path)
    imu = io.read_imu_csv(imu_path, columns=f.columns, accel_unit=f.accel_unit, gyro_unit=f.gyro_unit,
                          time_unit=f.time_unit, delimiter=f.delimiter or None, header=f.header,
                          skip_first=f.skip_first, skip_last=f.skip_last, time_tag=tag, time_offset=config.time_offset,
                          dv_unit=f.dv_unit, dtheta_unit=f.dtheta_unit)
    g = config.gnss_format
    kind = g.format if g.format != "auto" else ("pos" if Path(gnss_path).suffix.lower() == ".pos" else "csv")
    if kind == "pos":
        fixes = io.read_pos(gnss_path, qualities=g.qualities or None)
    else:
        fixes = io.read_fixes_csv(gnss_path, columns=g.columns, angle_unit=g.angle_unit, time_unit=g.time_unit,
                                  delimiter=g.delimiter or None, header=g.header)
        if g.qualities:
            fixes = fixes.select(np.isin(fixes.quality, g.qualities))
    imu = imu.rotated(mount_rotation(config))
    if config.imu_lowpass_hz is not None:
        try:
            imu = imu.lowpass(*config.imu_lowpass_hz)
        except ValueError as e:  # a cut-off above half the sample rate
            raise ValueError(f"imu_lowpass_hz: {e}") from None
    check(imu, fixes, config, Path(imu_path).name, Path(gnss_path).name)
    return imu, fixes


def check(imu: io.ImuLog, fixes: io.Fixes, config: ProcessConfig = ProcessConfig(), imu_name: str | None = None,
          gnss_name: str | None = None) -> list[Check]:
    """The plausibility checks of :mod:`jaxnav.process.checks` on an IMU log (body axes) and its
    fixes, before any filtering: raises :class:`~jaxnav.process.checks.LogCheckError` naming the
    file and the setting to change if one fails, else returns them all. The names default to
    the files the readers read."""
    return _check(imu, fixes, config, motion(config, imu, fixes), imu_name, gnss_name)


def _check(imu, fixes, config, mo, imu_name=None, gnss_name=None) -> list[Check]:
    name = lambda log, default: log.summary.path.name if log.summary is not None else default  # noqa: E731
    return check_logs(imu, mo.fx, config, mo.span, mo.speed, mo.speed_sigma, imu_name or name(imu, "IMU log"),
                      gnss_name or name(fixes, "GNSS fixes"))


@dataclass
class Processed:
    """What :func:`process` returns: the layout (model, prior, epochs, alignment), the filter's
    and the smoother's :class:`Solution` (the smoother's None when off) and raw results, the
    seconds each stage took, and the scores at the withheld and the used fixes."""

    layout: Layout
    filter: Solution
    smoother: Solution | None
    filter_result: FilterResult
    smoother_result: object
    seconds: dict = field(default_factory=dict)
    scores: dict = field(default_factory=dict)
    checks: list = field(default_factory=list)

    def summary(self) -> dict:
        """Plain numbers for a JSON report: data, alignment, noise, timings, scores."""
        lay = self.layout
        return {"epochs": int(len(lay.t) - 1), "fixes": int(lay.is_fix.sum()), "withheld": int(lay.withheld.sum()),
                "outages_s": [[float(a - lay.t[0]), float(b - lay.t[0])] for a, b in lay.coasts],
                "duration_s": float(lay.t[-1] - lay.t[0]), "steps_per_epoch": lay.K, "alignment": lay.alignment.summary(),
                "noise": lay.noise, "zupt_epochs": int(lay.zupt.sum()), "seconds": self.seconds, "scores": self.scores,
                "checks": [c.summary() for c in self.checks]}


def _antenna(model, means) -> np.ndarray:
    return np.asarray(jax.vmap(model.antenna_position)(means))


def score(layout: Layout, ned: np.ndarray) -> dict:
    """Antenna positions ned (J, 3) [m] at the epochs 1…J against the fixes there: per outage the
    largest horizontal and vertical error and their RMS over the outages (the coast scores of
    :func:`jaxnav.experiments.metrics.coast_scores`), and the RMS error at the fixes in use."""
    sel = layout.is_fix[1:]
    s = coast_scores(layout.ned_fix[1:][sel], layout.coast[1:][sel], len(layout.coasts), ned[sel])
    return {k: v for k, v in s.items() if k not in ("hor", "ver")}


def filter_setup(lay: Layout, config: ProcessConfig):
    """The model, linearization, data and save_every the filter runs with: the covariance
    propagated once per epoch (an interval model of the epoch's K steps) or at every IMU step."""
    if config.covariance_rate == "imu":
        return lay.model, FILTERS[config.filter](), (lay.ys, lay.us, lay.mask), lay.K
    method = BlockExtended() if config.filter == "EKF" else Unscented()  # the UKF: sigma points through each epoch
    return interval(lay.model), method, interval_data(lay.K, lay.ys, lay.us, lay.mask), 1


def process(imu: io.ImuLog, fixes: io.Fixes, config: ProcessConfig = ProcessConfig(),
            log: Callable[[str], None] | None = None) -> Processed:
    """Process an IMU log (body axes, on the fixes' clock: :func:`read_logs` gives both) with
    its fixes as ``config`` says: check (:func:`check`, before any filtering), align, filter,
    smooth, and give the solutions at the output epochs. ``log`` receives a line per stage (the command prints them)."""
    say = log or (lambda _: None)
    seconds = {}
    t0 = time.perf_counter()
    mo = motion(config, imu, fixes)
    checks = _check(imu, fixes, config, mo)
    lay = build(config, imu, fixes, mo)
    seconds["layout"] = time.perf_counter() - t0
    if config.tune:
        from .tune import tune_noise, tuned_layout

        t0 = time.perf_counter()
        say(f"tuning the noise densities by maximum likelihood from {lay.noise['source']}'s")
        tuned = tune_noise(lay)
        lay = tuned_layout(lay, tuned)
        seconds["tune"] = time.perf_counter() - t0
        ll0, ll1 = tuned.log_likelihood
        stop = "at a stationary point" if tuned.converged else f"not converged: {tuned.message}"
        say(f"tuned in {seconds['tune']:.0f} s ({tuned.steps} L-BFGS-B steps, {stop}): "
            f"log-likelihood {ll0:.1f} -> {ll1:.1f} over {tuned.fixes} fixes")
    a = lay.alignment
    say(f"aligned by {a.method} ({a.reason}): roll {np.degrees(a.roll):.2f}°, pitch {np.degrees(a.pitch):.2f}°, "
        f"heading {np.degrees(a.yaw):.2f}° ± {np.degrees(a.heading_sigma):.2g}°")
    say(f"{len(lay.t) - 1} epochs of {lay.K} steps, {int(lay.is_fix.sum())} fixes ({int(lay.withheld.sum())} withheld); "
        f"noise {lay.noise['source']}: vrw {lay.noise['vrw']:.3g} m/s/√s, arw {lay.noise['arw']:.3g} rad/√s")
    model, method, (ys, us, mask), every = filter_setup(lay, config)
    t0 = time.perf_counter()
    r = gaussian_filter(model, lay.prior, ys, method=method, us=us, mask=mask, save_every=every)
    jax.block_until_ready(r.cov)
    seconds["filter"] = time.perf_counter() - t0
    say(f"{config.filter} filter: {seconds['filter']:.1f} s")
    s = None
    if config.smoother:
        t0 = time.perf_counter()
        s = gaussian_smoother(model, lay.prior, r, method=method, us=us, save_every=every)
        jax.block_until_ready(s.cov)
        seconds["smoother"] = time.perf_counter() - t0
        say(f"{'RTS' if config.filter == 'EKF' else 'unscented RTS'} smoother: {seconds['smoother']:.1f} s")
    t0 = time.perf_counter()
    used = lay.is_fix[1:] & ~lay.withheld[1:]
    sols = {kind: solution(lay.model, lay.t[1:], res.mean, res.cov, used, lay.quality[1:], kind, config.output_point)
            for kind, res in (("filter", r), ("smoother", s)) if res is not None}
    # The filter is scored by its prediction at each fix (before that fix's update), the smoother as is.
    scores = {"filter": score(lay, _antenna(lay.model, r.pred_mean))}
    if s is not None:
        scores["smoother"] = score(lay, _antenna(lay.model, s.mean))
    seconds["solution"] = time.perf_counter() - t0
    return Processed(lay, sols["filter"], sols.get("smoother"), r, s, seconds, scores, checks)
