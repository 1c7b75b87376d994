"""Noise densities by maximum likelihood from the log's own fixes (jaxnav.process.tune) against
the densities a simulated log was drawn with."""

import argparse
import math

import jax
import numpy as np
import pytest

from jaxnav.nav.imu import GRADES
from jaxnav.process import GnssFormat, ImuFormat, ProcessConfig, process, read_logs
from jaxnav.process.command import add_arguments, resolve
from jaxnav.process.tune import counted_epochs
from jaxnav.sim.survey import vehicle_survey, write_logs

from test_process import GNSS_COLUMNS


@pytest.fixture(scope="module")
def mems_log(tmp_path_factory):
    """A MEMS unit (IMU400C: its velocity random walk shows at 5 Hz against 5 mm fixes) logging
    increments at 50 Hz over 50 s of a vehicle survey."""
    sc = vehicle_survey(static=10.0, blocks=1, side=40.0, rate=50.0)
    return write_logs(tmp_path_factory.mktemp("mems"), sc, "IMU400C", jax.random.PRNGKey(11), fix_rate=5.0,
                      fix_sigma=(0.005, 0.005, 0.01), increments=True)


@pytest.mark.optimized
def test_tuned_density_lands_on_the_drawn_one(mems_log):
    """Started 3x off, the fitted velocity random walk and the fixes' σ come back to those the log
    was drawn with, within 3 of their standard errors, at a stationary point of the likelihood,
    and the filter then runs with them. The coast's fixes and the first one after never count.
    (With the covariance held over each epoch instead, the fit lands 3.3 standard errors above
    the drawn vrw: the held covariance's own approximation, which the likelihood sees.)"""
    g = GRADES["IMU400C"]
    cfg = ProcessConfig(grade="IMU400C", vrw=3 * g.vrw, arw=g.arw / 3, antenna_lever_arm=(0.5, 0.0, -1.2),
                        outages=((25.0, 35.0),), output_point="imu", covariance_rate="imu", tune=True,
                        smoother=False, gnss_format=GnssFormat(columns=GNSS_COLUMNS),
                        imu_format=ImuFormat(columns=("t", "dvx", "dvy", "dvz", "dthx", "dthy", "dthz")))
    res = process(*read_logs(mems_log["imu"], mems_log["gnss"], cfg), cfg)
    lay = res.layout
    keep = counted_epochs(lay)
    coast = np.flatnonzero(lay.withheld[1:])
    after = np.flatnonzero(~lay.withheld[1:] & lay.is_fix[1:] & (np.arange(len(keep)) > coast[-1]))[0]
    assert not keep[coast].any() and not keep[after] and keep[after + 1]
    tuned = lay.noise["tuned"]
    ll0, ll1 = tuned["log_likelihood"]
    assert ll1 > ll0 and tuned["converged"] and tuned["gradient"] < 1e-2, tuned
    assert tuned["evaluations"] > tuned["steps"] > 3
    for name, drawn in (("vrw", g.vrw), ("fix_sigma_scale", 1.0)):
        fit, se = tuned["values"][name], tuned["relative_se"][name]
        assert se is not None and se < 0.2, (name, tuned["relative_se"])
        assert abs(math.log(fit / drawn)) < 3 * se, (name, fit, drawn, se)
    assert abs(math.log(tuned["values"]["vrw"] / g.vrw)) < 0.25 * math.log(3)  # well inside where it started
    assert lay.noise["vrw"] == tuned["values"]["vrw"] and float(lay.model.vrw) == tuned["values"]["vrw"]
    assert lay.noise["source"].startswith("tuned") and res.seconds["tune"] > 0


def test_tune_flag():
    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(["--imu", "i.csv", "--gnss", "g.pos", "--out", "o", "--tune"])
    assert resolve(args).tune and not resolve(p.parse_args(["--imu", "i", "--gnss", "g", "--out", "o"])).tune
