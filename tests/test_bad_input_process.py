"""Bad logs for `jaxnav process`: each fault written into a copy of a simulated survey's files,
refused before any filtering with one line naming the file and the setting to change (exit
code 2), and the same survey with correct settings passing every check."""

import json
import math

import jax
import numpy as np
import pytest

from jaxnav.cli import main
from jaxnav.nav.imu import DEG, G0
from jaxnav.process import GnssFormat, ImuFormat, ProcessConfig, check, read_logs
from jaxnav.process.checks import LogCheckError
from jaxnav.sim.survey import vehicle_survey, write_logs

GNSS_COLUMNS = ("t", "lat", "lon", "h", "sdn", "sde", "sdd", "vn", "ve", "vd", "sdvn", "sdve", "sdvd")
CFG = ProcessConfig(grade="HG1700", antenna_lever_arm=(0.5, 0.0, -1.2), gnss_format=GnssFormat(columns=GNSS_COLUMNS))


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """A 70 s HG1700 survey (20 s parked) as CSV, and its IMU table."""
    paths = write_logs(tmp_path_factory.mktemp("survey"), vehicle_survey(static=20.0, blocks=1, side=80.0), "HG1700",
                       jax.random.PRNGKey(7))
    return paths, np.loadtxt(paths["imu"], delimiter=",", skiprows=1)


def _imu_file(tmp_path, table, name="imu.csv"):
    path = tmp_path / name
    np.savetxt(path, table, delimiter=",", header="t,ax,ay,az,gx,gy,gz", comments="", fmt="%.17g")
    return path


def _refused(imu, gnss, cfg, *needles):
    with pytest.raises(LogCheckError) as e:
        read_logs(imu, gnss, cfg)
    msg = str(e.value)
    assert "\n" not in msg and all(n in msg for n in needles), msg
    return e.value


def test_correct_survey_passes_every_check(survey):
    paths, _ = survey
    imu, fixes = read_logs(paths["imu"], paths["gnss"], CFG)
    checks = check(imu, fixes, CFG)
    names = {c.name for c in checks}
    assert {"imu_gap", "accel_norm_at_rest", "gyro_norm_at_rest", "gravity_tilt"} <= names, names
    assert all(c.passed for c in checks), checks
    rest = {c.name: c for c in checks}
    assert abs(rest["accel_norm_at_rest"].value - 9.80) < 0.01  # the simulated unit at rest senses gravity
    assert rest["gravity_tilt"].value < 0.5


@pytest.mark.parametrize("scale, declared, setting", [
    (1000.0 / G0, "g", "accel_unit"),        # written in mg, declared g: 1000x too large
    (1.0 / G0, "mg", "accel_unit"),          # written in g, declared mg: 1000x too small
])
def test_accelerometer_units_off(survey, tmp_path, scale, declared, setting):
    paths, table = survey
    t = table.copy()
    t[:, 1:4] *= scale
    cfg = CFG.replace(imu_format=ImuFormat(accel_unit=declared))
    err = _refused(_imu_file(tmp_path, t), paths["gnss"], cfg, "imu.csv", setting, "at rest")
    assert [c.name for c in err.checks if not c.passed][0] == "accel_norm_at_rest"


def test_process_checks_logs_built_in_python(survey):
    """process() runs the same checks on an ImuLog a user built: refused before any filtering."""
    import dataclasses

    from jaxnav.process import process

    paths, _ = survey
    imu, fixes = read_logs(paths["imu"], paths["gnss"], CFG)
    with pytest.raises(LogCheckError, match="accel_unit looks wrong"):
        process(dataclasses.replace(imu, accel=imu.accel * 1000.0), fixes, CFG)


def test_gyro_in_degrees_declared_radians(survey, tmp_path):
    paths, table = survey
    t = table.copy()
    t[:, 4:7] /= DEG
    _refused(_imu_file(tmp_path, t), paths["gnss"], CFG, "imu.csv", "gyro_unit", "Earth rate")


def test_gyro_in_radians_declared_degrees_on_a_navigation_grade_unit(tmp_path):
    """A gyro that sees Earth rate (an LN-100 survey) reads far below it when rad/s is declared
    as °/s; with the right unit it passes."""
    paths = write_logs(tmp_path, vehicle_survey(static=20.0, blocks=1, side=80.0), "LN-100", jax.random.PRNGKey(8))
    cfg = CFG.replace(grade="LN-100")
    assert all(c.passed for c in check(*read_logs(paths["imu"], paths["gnss"], cfg), cfg))
    _refused(paths["imu"], paths["gnss"], cfg.replace(imu_format=ImuFormat(gyro_unit="deg/s")), "gyro_unit", " to ")


def test_mount_that_puts_gravity_on_another_axis(survey):
    paths, _ = survey
    err = _refused(paths["imu"], paths["gnss"], CFG.replace(mount_deg=(90.0, 0.0, 0.0)), "mount_deg", "along")
    tilt = next(c for c in err.checks if c.name == "gravity_tilt")
    assert 85 < tilt.value < 95


def test_gap_in_the_imu_log(survey, tmp_path):
    paths, table = survey
    t = table[(table[:, 0] < table[0, 0] + 40.0) | (table[:, 0] > table[0, 0] + 43.0)]
    _refused(_imu_file(tmp_path, t), paths["gnss"], CFG, "imu.csv", "gap of 3", "max_imu_gap")
    imu, fixes = read_logs(_imu_file(tmp_path, t), paths["gnss"], CFG.replace(max_imu_gap=5.0))  # a stated limit
    assert len(imu) == len(t)


def test_static_span_that_contains_motion(survey):
    paths, _ = survey
    _refused(paths["imu"], paths["gnss"], CFG.replace(static_seconds=40.0), "static_seconds = 40", "GNSS speed")
    read_logs(paths["imu"], paths["gnss"], CFG.replace(static_seconds=15.0))  # inside the parked span: fine


@pytest.mark.parametrize("outages, needle", [
    (((500.0, 600.0),), "holds no fix"),
    (((0.0, 1e4),), "withhold every fix"),
])
def test_outages_outside_the_data_or_leaving_no_fix(survey, outages, needle):
    paths, _ = survey
    _refused(paths["imu"], paths["gnss"], CFG.replace(outages=outages), "gnss.csv", needle)


def test_command_refuses_before_filtering(survey, tmp_path, capsys):
    """Through the command: exit code 2 and one line, for a bad unit and for an --out that is a
    file (refused before reading), with no output written."""
    paths, table = survey
    t = table.copy()
    t[:, 4:7] /= DEG
    bad = _imu_file(tmp_path, t)
    out = tmp_path / "out"
    toml = tmp_path / "c.toml"
    toml.write_text('grade = "HG1700"\n[gnss_format]\ncolumns = [' + ", ".join(f'"{c}"' for c in GNSS_COLUMNS) + "]\n")
    assert main(["process", "--imu", str(bad), "--gnss", str(paths["gnss"]), "--config", str(toml), "--out", str(out),
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "gyro_unit" in err and not out.exists()
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    assert main(["process", "--imu", str(paths["imu"]), "--gnss", str(paths["gnss"]), "--config", str(toml),
                 "--out", str(blocker), "--quiet"]) == 2
    assert "is a file" in capsys.readouterr().err


def test_summary_json_is_valid_without_outages(tmp_path):
    """NaN and inf become null: the summary stays valid JSON (a withheld-free run has no outage score)."""
    from jaxnav.process.command import json_safe

    text = json.dumps(json_safe({"a": math.nan, "b": [1.0, math.inf], "c": np.float64(2.0), "d": np.arange(2)}),
                      allow_nan=False)
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": 2.0, "d": [0, 1]}


def test_choice_errors_list_every_accepted_form(tmp_path):
    from jaxnav.process import load_config

    for line, needles in (('output_rate = "10"', ("'fixes', 'imu' or a rate in Hz", "not \"10\"")),
                          ('outages = "all"', ("'protocol'", "[start, end]")),
                          ('filter = "PF"', ("['EKF', 'UKF']",))):
        (tmp_path / "c.toml").write_text(line + "\n")
        with pytest.raises(ValueError) as e:
            load_config(tmp_path / "c.toml")
        assert all(n in str(e.value) for n in needles), str(e.value)


def test_sigma_envelope_between_fixes():
    """The figure draws a σ that grows between fixes and drops at each as its envelope: per fix
    interval the largest and the smallest value, at the interval's end."""
    from jaxnav.process.plot import envelope

    t = np.arange(12.0)
    is_fix = np.zeros(12, bool)
    is_fix[::4] = True
    sigma = np.tile([1.0, 2.0, 3.0, 4.0], 3)
    te, hi, lo = envelope(t, sigma, is_fix)
    np.testing.assert_array_equal(te, [3.0, 7.0, 11.0])
    np.testing.assert_array_equal(hi, [4.0, 4.0, 4.0])
    np.testing.assert_array_equal(lo, [1.0, 1.0, 1.0])


def test_imu_lowpass_is_applied_as_read_and_refused_where_it_cannot_be(survey):
    """imu_lowpass_hz filters the samples as read: over the parked span the gyros' white noise
    keeps the share of its standard deviation that the filter's own response predicts (the
    forward-backward filter's |H|⁴ integrated to half the sample rate); cut-offs at or above
    half the sample rate, or not two positive numbers, are refused naming the setting."""
    from scipy.signal import butter, sosfreqz

    paths, table = survey
    raw, _ = read_logs(paths["imu"], paths["gnss"], CFG)
    low, _ = read_logs(paths["imu"], paths["gnss"], CFG.replace(imu_lowpass_hz=(10.0, 10.0)))
    fs = 1.0 / float(np.median(np.diff(raw.t)))
    parked = (raw.t > raw.t[0] + 2.0) & (raw.t < raw.t[0] + 18.0)  # clear of the filter's edge transients
    ratio = np.std(low.gyro[parked] - low.gyro[parked].mean(0)) / np.std(raw.gyro[parked] - raw.gyro[parked].mean(0))
    f, h = sosfreqz(butter(4, 10.0, fs=fs, output="sos"), worN=20000, fs=fs)
    predicted = math.sqrt(np.trapezoid(np.abs(h) ** 4, f) / (fs / 2))
    assert abs(ratio / predicted - 1) < 0.1, (ratio, predicted)
    np.testing.assert_array_equal(low.t, raw.t)
    with pytest.raises(ValueError, match=r"imu_lowpass_hz: accel_hz must lie in \(0, 50"):
        read_logs(paths["imu"], paths["gnss"], CFG.replace(imu_lowpass_hz=(60.0, 10.0)))
    for bad in ((0.0, 10.0), (10.0,), (float("nan"), 5.0)):
        with pytest.raises(ValueError, match="imu_lowpass_hz must be two cut-offs"):
            CFG.replace(imu_lowpass_hz=bad)
