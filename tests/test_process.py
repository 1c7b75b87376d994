"""The processing pipeline for a user's own logs: a simulated tactical-grade survey written as
CSV and processed by the command, against the truth; gyrocompassing; the solution writers,
the TOML config and the readers' fast path."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import io
from jaxnav.cli import main
from jaxnav.io import text, writers
from jaxnav.nav import alignment, earth
from jaxnav.nav.attitude import euler_to_dcm
from jaxnav.nav.imu import DEG, GRADES, Increments, corrupt_batch
from jaxnav.process import GnssFormat, ImuFormat, ProcessConfig, Solution, dumps, load_config, process, read_logs
from jaxnav.process.layout import build
from jaxnav.sim.survey import vehicle_survey, write_logs

from test_real_data import EXCERPT

GNSS_COLUMNS = ("t", "lat", "lon", "h", "sdn", "sde", "sdd", "vn", "ve", "vd", "sdvn", "sdve", "sdvd")
CHI2_3_99 = 11.345  # χ²₃ 99 % point


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """70 s of a tactical-grade (HG1700) IMU at 100 Hz on a vehicle (20 s parked, one block of
    80 m sides at 8 m/s), 1 Hz antenna fixes 1.2 m above it with velocities."""
    folder = tmp_path_factory.mktemp("survey")
    sc = vehicle_survey(static=20.0, blocks=1, side=80.0)
    return write_logs(folder, sc, "HG1700", jax.random.PRNGKey(3))


def _truth_errors(sol, truth):
    k = np.searchsorted(truth[:, 0], sol.t - 1e-6)
    lat, lon, h = np.radians(truth[k, 1]), np.radians(truth[k, 2]), truth[k, 3]
    e = np.asarray(earth.ned_offset(lat, h, sol.lat - lat, sol.lon - lon, sol.h - h))
    nees = np.einsum("ni,nij,nj->n", e, np.linalg.inv(sol.position_cov), e)
    de = np.angle(np.exp(1j * (sol.euler[:, 2] - np.radians(truth[k, 9]))))
    return e, nees, de / sol.euler_sigma[:, 2]


SURVEY_CONFIG = ProcessConfig(grade="HG1700", antenna_lever_arm=(0.5, 0.0, -1.2), outages=((25.0, 55.0),),
                              output_point="imu", gnss_format=GnssFormat(columns=GNSS_COLUMNS))


@pytest.fixture(scope="module")
def processed(survey):
    """The survey processed with a 30 s outage (filter and smoother)."""
    return process(*read_logs(survey["imu"], survey["gnss"], SURVEY_CONFIG), SURVEY_CONFIG)


def test_simulated_survey_through_the_command(survey, processed, tmp_path, capsys):
    """CSV files in, `jaxnav process` with a 30 s outage: every file written, the CSV equal to
    the pipeline's solution, course alignment chosen, and through the outage the smoother's
    largest error less than half the filter's."""
    cfg = SURVEY_CONFIG
    (tmp_path / "survey.toml").write_text(dumps(cfg))
    out = tmp_path / "out"
    assert main(["process", "--imu", str(survey["imu"]), "--gnss", str(survey["gnss"]), "--config",
                 str(tmp_path / "survey.toml"), "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "alignment: course" in printed and "smoother" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["withheld"] == 30 and summary["alignment"]["method"] == "course", summary
    for name in ("filter.csv", "filter.pos", "smoother.csv", "smoother.pos", "track.geojson", "track.kml",
                 "config.toml", "summary.png"):
        assert (out / name).stat().st_size > 100, name
    assert load_config(out / "config.toml") == cfg
    assert all(c["passed"] for c in summary["checks"]) and len(summary["checks"]) >= 5, summary["checks"]
    res = processed
    table = np.loadtxt(out / "filter.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 1:3], np.degrees(np.column_stack([res.filter.lat, res.filter.lon])), atol=1e-12)
    truth = np.loadtxt(survey["truth"], delimiter=",", skiprows=1)
    outage = res.layout.withheld[1:]
    e_f, e_s = (np.hypot(*_truth_errors(s, truth)[0][outage, :2].T).max() for s in (res.filter, res.smoother))
    assert 0.05 < e_f and e_s < 0.5 * e_f, (e_f, e_s)


def test_simulated_survey_is_consistent(survey, processed, tmp_path):
    """Three independent surveys (IMU errors, noise and fix errors drawn anew), processed with a
    30 s outage: the filter's and the smoother's IMU positions agree with the truth within their
    own σ: the position NEES over all runs and fix epochs averages near 3 (χ²₃) and stays below
    χ²₃'s 99 % point at 95 % of them (errors are correlated in time, so one run alone can sit a
    while above it); heading errors within 3.5σ everywhere."""
    sc = vehicle_survey(static=20.0, blocks=1, side=80.0)
    runs = [processed] + [write_logs(tmp_path / str(k), sc, "HG1700", jax.random.PRNGKey(k)) for k in (4, 5)]
    truth = np.loadtxt(survey["truth"], delimiter=",", skiprows=1)
    stats = {"filter": [], "smoother": []}
    for paths in runs:
        res = paths if paths is processed else process(*read_logs(paths["imu"], paths["gnss"], SURVEY_CONFIG),
                                                        SURVEY_CONFIG)
        for sol in (res.filter, res.smoother):
            _, nees, heading_z = _truth_errors(sol, truth)
            stats[sol.kind].append((nees, np.abs(heading_z).max()))
    for kind, st in stats.items():
        nees = np.concatenate([n for n, _ in st])
        worst_heading = max(h for _, h in st)
        assert 2.0 < nees.mean() < 4.5 and (nees < CHI2_3_99).mean() > 0.95, (kind, nees.mean(), (nees < CHI2_3_99).mean())
        assert worst_heading < 3.5, (kind, worst_heading)


def _by_name(sol) -> dict:
    """The solution's values under each CSV column's name, written out here independently of the writer."""
    deg = np.degrees
    cols = {"t": sol.t, "lat_deg": deg(sol.lat), "lon_deg": deg(sol.lon), "h": sol.h,
            "fix_used": sol.used.astype(float), "quality": sol.quality.astype(float)}
    for i, a in enumerate("ned"):
        cols[f"v{a}"], cols[f"sd_{a}"], cols[f"sd_v{a}"] = sol.velocity[:, i], sol.position_sigma[:, i], sol.velocity_sigma[:, i]
    for i, a in enumerate(("roll", "pitch", "heading")):
        cols[f"{a}_deg"], cols[f"sd_{a}_deg"] = deg(sol.euler[:, i]), deg(sol.euler_sigma[:, i])
    for g, group in enumerate(("ba", "ka", "bg", "kg")):
        for i, a in enumerate("xyz"):
            cols[f"{group}_{a}"], cols[f"sd_{group}_{a}"] = sol.sensor[:, 3 * g + i], sol.sensor_sigma[:, 3 * g + i]
    return cols


def test_written_csv_round_trips_by_name(processed, tmp_path):
    """Each written CSV, read back with the csv module, with NumPy's named columns and with pandas
    where installed: the header names exactly the fields of every row, and every column equals
    the solution's value of that name (the sensor errors under their own names, by the model's layout)."""
    import csv

    for sol in (processed.filter, processed.smoother):
        path = tmp_path / f"{sol.kind}.csv"
        writers.write_csv(sol, path)
        want = _by_name(sol)
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == list(writers.CSV_COLUMNS) and set(rows[0]) == set(want), rows[0]
        assert all(len(r) == len(rows[0]) for r in rows[1:]) and len(rows) == len(sol) + 1
        by_csv = {name: np.array([float(r[j]) for r in rows[1:]]) for j, name in enumerate(rows[0])}
        named = np.genfromtxt(path, delimiter=",", names=True)
        for name, v in want.items():
            np.testing.assert_array_equal(by_csv[name], v, err_msg=name)
            np.testing.assert_array_equal(named[name], v, err_msg=name)
        try:
            import pandas as pd
        except ImportError:
            continue
        frame = pd.read_csv(path)
        for name, v in want.items():
            np.testing.assert_array_equal(frame[name].to_numpy(), v, err_msg=name)
    lay = processed.layout
    xs = lay.model.state_fields
    np.testing.assert_array_equal(processed.filter.sensor[:, 6:9], np.asarray(processed.filter_result.mean)[:, xs["b_g"]])


def test_sensor_errors_against_the_truth(survey, processed):
    """The sensor-error estimates against the IMU errors the survey drew: at the last epoch the
    12 normalized errors' sum of squares is below χ²₁₂'s 99.9 % point, and the components the
    survey observes (σ shrunk to under half the prior: the accelerometer biases) lie within 3σ."""
    e = survey["errors"]
    truth = np.concatenate([np.asarray(v) for v in (e.accel_bias, e.accel_sf, e.gyro_bias, e.gyro_sf)])
    for sol in (processed.filter, processed.smoother):
        z = (sol.sensor[-1] - truth) / sol.sensor_sigma[-1]
        assert (z**2).sum() < 32.91, (sol.kind, z)
    f = processed.filter
    seen = f.sensor_sigma[-1] < 0.5 * f.sensor_sigma[0]
    assert seen[:3].all(), f.sensor_sigma[-1] / f.sensor_sigma[0]
    z = (f.sensor[-1] - truth) / f.sensor_sigma[-1]
    assert np.all(np.abs(z[seen]) < 3.0), z[seen]


def test_zero_velocity_updates_where_parked(survey):
    """The rest detector (IMU quiet, the fix not moving) picks the parked epochs at either end
    and none of the drive (where a vibration-free IMU at constant speed looks parked too, and
    the fixes' speed vetoes it)."""
    cfg = ProcessConfig(grade="HG1700", zupt_sigma=0.01, gnss_format=GnssFormat(columns=GNSS_COLUMNS))
    lay = build(cfg, *read_logs(survey["imu"], survey["gnss"], cfg))
    truth = np.loadtxt(survey["truth"], delimiter=",", skiprows=1)
    speed = np.hypot(*truth[np.searchsorted(truth[:, 0], lay.t - 1e-6), 4:6].T)
    assert lay.zupt.sum() >= 20 and speed[lay.zupt].max() < 0.05, (lay.zupt.sum(), speed[lay.zupt].max())
    assert np.all(lay.mask[lay.K - 1::lay.K][lay.zupt[1:], 3:6])


def test_gyrocompass_within_its_predicted_sigma():
    """A static HG1700, 60 s at 100 Hz, 200 draws of its errors: levelled and gyrocompassed,
    the heading errors over their predicted σ (√(b² + arw²/T) / (Ω cos φ), about 6°) have unit
    spread and no bias."""
    lat, T, heading = 40.0 * DEG, 6000, 70.0 * DEG
    g = GRADES["HG1700"]
    euler = jnp.array([2.0 * DEG, -1.0 * DEG, heading])
    C_bn = euler_to_dcm(euler).T
    dt = 0.01
    dv = jnp.broadcast_to(-C_bn @ earth.gravity_ned(jnp.asarray(lat), jnp.asarray(300.0)) * dt, (T, 3))
    dth = jnp.broadcast_to(C_bn @ earth.earth_rate_ned(jnp.asarray(lat)) * dt, (T, 3))
    meas, _ = corrupt_batch(jax.random.split(jax.random.PRNGKey(5), 200), Increments(jnp.full(T, dt), dv, dth), g)
    f, w = np.asarray(meas.dv.mean(1)) / dt, np.asarray(meas.dtheta.mean(1)) / dt
    err = []
    for fi, wi in zip(f, w):
        roll, pitch = alignment.level(fi)
        err.append(np.angle(np.exp(1j * (alignment.gyrocompass(wi, roll, pitch) - heading))))
    z = np.asarray(err) / alignment.gyrocompass_sigma(g.gyro_bias, g.arw, T * dt, lat)
    assert 0.85 < z.std() < 1.15 and abs(z.mean()) < 0.2, (z.std(), z.mean())


def test_pipeline_gyrocompasses_a_navigation_grade_unit_at_rest(tmp_path):
    """A parked LN-100 with fixes: 'auto' chooses gyrocompassing (nothing moves, and its
    predicted σ beats the in-motion fallback by far), and finds the heading within 3σ, with
    Earth rate removed from the gyro bias (a few hundredths of °/h, not Earth rate's 15)."""
    from jaxnav.sim.path import PathBuilder
    from jaxnav.sim.scenarios import _scenario

    sc = _scenario("parked", PathBuilder(0.01, 123.0 * DEG).stop(60.0), 40.0, -105.0, 300.0)
    paths = write_logs(tmp_path, sc, "LN-100", jax.random.PRNGKey(1), antenna=(0.0, 0.0, -1.0))
    cfg = ProcessConfig(grade="LN-100", antenna_lever_arm=(0.0, 0.0, -1.0), gnss_format=GnssFormat(columns=GNSS_COLUMNS))
    a = build(cfg, *read_logs(paths["imu"], paths["gnss"], cfg)).alignment
    sigma = alignment.gyrocompass_sigma(GRADES["LN-100"].gyro_bias, GRADES["LN-100"].arw, a.static[1] - a.static[0],
                                        40.0 * DEG)
    assert a.method == "gyrocompass" and a.heading_sigma == pytest.approx(sigma)
    assert abs(np.angle(np.exp(1j * (a.yaw - 123.0 * DEG)))) < 3 * sigma, (np.degrees(a.yaw), np.degrees(sigma))
    bias = np.asarray(paths["errors"].gyro_bias)
    assert np.abs(a.gyro_bias[2] - bias[2]) < 0.05 * DEG / 3600, (a.gyro_bias, bias)


def _solution(n=40, seed=0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 3, 3)) * 0.03
    return Solution(1_750_000_000.0 + 0.25 * np.arange(n) + 0.001, np.radians(40.0 + 1e-5 * rng.normal(size=n)),
                    np.radians(-105.0 + 1e-5 * rng.normal(size=n)), 1600 + rng.normal(size=n),
                    rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), A @ A.transpose(0, 2, 1) + 1e-6 * np.eye(3),
                    0.01 + rng.random((n, 3)) * 0.05, rng.random((n, 3)) * 0.01, rng.normal(size=(n, 12)) * 1e-3,
                    rng.random((n, 12)) * 1e-3, rng.random(n) < 0.7, np.ones(n, int), "smoother", "antenna")


@pytest.mark.parametrize("time_format", ["calendar", "week"])
def test_pos_written_then_read_back(tmp_path, time_format):
    """RTKLIB's layout (header ending with the column names, 24 fields, its widths) and the
    numbers back to the printed precision, the ENU cross terms included."""
    sol = _solution()
    path = tmp_path / "sol.pos"
    writers.write_pos(sol, path, time_format=time_format)
    lines = path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("%")]
    assert head[-1].split()[1:5] == ["GPST", "latitude(deg)", "longitude(deg)", "height(m)"]
    assert head[-1].split()[-3:] == ["sdvne", "sdveu", "sdvun"] and all(len(ln.split()) == 24 for ln in lines[len(head):])
    back = io.read_pos(path)
    np.testing.assert_allclose(back.t, sol.t, atol=5e-4)
    np.testing.assert_allclose(np.degrees(back.lat), np.degrees(sol.lat), atol=5e-10)
    np.testing.assert_allclose(np.degrees(back.lon), np.degrees(sol.lon), atol=5e-10)
    np.testing.assert_allclose(back.h, sol.h, atol=5e-5)
    np.testing.assert_allclose(back.sigma, sol.position_sigma, atol=5e-5)
    # the signed square roots are printed to 0.1 mm: covariances back to about 2·√|P|·5e-5
    P = back.covariance()
    tol = 2 * np.sqrt(np.abs(sol.position_cov)) * 5e-5 + 1e-8
    assert np.all(np.abs(P - sol.position_cov) <= tol)
    np.testing.assert_allclose(back.velocity, sol.velocity, atol=5e-6)
    np.testing.assert_array_equal(back.quality, np.where(sol.used, 1, 5))


def test_geojson_kml_csv(tmp_path):
    sol = _solution()
    writers.write_geojson(sol, tmp_path / "t.geojson", every=2)
    gj = json.loads((tmp_path / "t.geojson").read_text())
    coords = np.asarray(gj["features"][0]["geometry"]["coordinates"])
    np.testing.assert_allclose(coords[:, :2], np.degrees(np.column_stack([sol.lon, sol.lat]))[::2], atol=1e-9)
    writers.write_kml(sol, tmp_path / "t.kml")
    assert (tmp_path / "t.kml").read_text().count(",") == 2 * len(sol)
    writers.write_csv(sol, tmp_path / "t.csv")
    table = np.loadtxt(tmp_path / "t.csv", delimiter=",", skiprows=1)
    assert table.shape == (len(sol), len(writers.CSV_COLUMNS))
    np.testing.assert_array_equal(table, writers.solution_table(sol))


def test_toml_round_trip_and_errors(tmp_path):
    cfg = ProcessConfig(grade="HG1700", vrw=1e-3, outages=((10.0, np.float64(40.0)), (100.0, 160.0)), output_rate=10.0,
                        nhc_sigma=0.2, imu_lowpass_hz=(10.0, 8.0),
                        imu_format=ImuFormat(columns=("t", "dvx", "dvy", "dvz", "dthx", "dthy", "dthz"),
                                             delimiter="", time_tag="log.tag"),
                        gnss_format=GnssFormat(format="pos", qualities=(1, 2)))
    p = tmp_path / "c.toml"
    p.write_text(dumps(cfg))
    assert load_config(p) == cfg
    for text_, match in (("grade = 3\n", "grade has the wrong type"), ("vrww = 1.0\n", "unknown setting 'vrww'"),
                         ("[imu_format]\nheader = -1\n", "imu_format.header"), ("filter = 'PF'\n", "filter must be"),
                         ("outages = [[5.0, 1.0]]\n", "outages"), ("grade = \n", "not valid TOML"),
                         ("imu_lowpass_hz = [10.0]\n", "imu_lowpass_hz")):
        p.write_text(text_)
        with pytest.raises(ValueError, match=match):
            load_config(p)


def _bundled_imu_files():
    from jaxnav.experiments import real_data as R

    files = [(EXCERPT / "imu.csv", io.RTKLIB_EXPLORER_IMU, 0, 0)]
    for ds in R.DATASETS.values():
        if (R.DATA / ds.imu_file).exists():
            files.append((R.DATA / ds.imu_file, io.RTKLIB_EXPLORER_IMU, *ds.skip_records))
    return files


def test_fast_reader_equals_the_slow_one(monkeypatch, tmp_path):
    """On every bundled IMU log the C parser gives the line-by-line reader's numbers, line
    numbers and summary; a file it cannot vouch for falls back to the line-exact error."""
    for path, fmt, first, last in _bundled_imu_files():
        fast = io.read_imu_csv(path, **fmt, skip_first=first, skip_last=last)
        with monkeypatch.context() as m:
            m.setattr(text, "_fast_numeric", lambda *a: None)
            slow = io.read_imu_csv(path, **fmt, skip_first=first, skip_last=last)
        for f in ("t", "accel", "gyro"):
            np.testing.assert_array_equal(getattr(fast, f), getattr(slow, f))
        assert str(fast.summary) == str(slow.summary) and fast.summary.skipped == slow.summary.skipped
    good = "\n".join(f"{i},{i * 0.1},0,0,0,0,9.8" for i in range(8))
    for bad, line, what in (("3,nan,0,0,0,0,9.8", 4, "not finite"), ("3,0.1,0,0,0,9.8", 4, "6 fields"),
                            ("3,x,0,0,0,0,9.8", 4, "not a number"), ("", 4, "blank line")):
        rows = good.splitlines()
        rows[3] = bad
        (tmp_path / "imu.csv").write_text("t,ax,ay,az,gx,gy,gz\n" + "\n".join(rows) + "\n")
        with pytest.raises(io.DataError, match=f":{line + 1}: .*{what}"):
            io.read_imu_csv(tmp_path / "imu.csv", columns=("t", "ax", "ay", "az", "gx", "gy", "gz"), header=1)


def test_increment_logs_are_kept_exact(tmp_path):
    """An IMU that logs increments: read as mean rates, its increments come back exactly, and
    laid out on epochs between the stamps the segments add up to the same totals."""
    rng = np.random.default_rng(2)
    t = 100.0 + np.cumsum(rng.uniform(0.009, 0.011, 301))
    inc = rng.normal(size=(301, 6)) * 1e-3
    inc[0] = 0
    np.savetxt(tmp_path / "inc.csv", np.column_stack([t, inc]), delimiter=",", fmt="%.17g",
               header="t,dvx,dvy,dvz,dthx,dthy,dthz", comments="")
    log = io.read_imu_csv(tmp_path / "inc.csv", columns=("t", "dvx", "dvy", "dvz", "dthx", "dthy", "dthz"), header=1)
    assert log.sampling == "mean"
    back = log.increments()
    np.testing.assert_allclose(back.dv, inc[1:, :3], rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(back.dtheta, inc[1:, 3:], rtol=1e-13, atol=1e-18)
    epochs = np.array([t[0] + 0.0123, t[100] - 0.004, t[200] + 0.001, t[-1] - 0.0077])
    dv, dth, dt, *_ = io.timeline.fix_segments(log, epochs)
    k0, k1 = np.searchsorted(t, epochs[[0, -1]])  # whole intervals inside, and the partial ones at the ends
    whole = inc[k0 + 1:k1, :3].sum(0)
    part = inc[k0, :3] * (t[k0] - epochs[0]) / (t[k0] - t[k0 - 1]) + inc[k1, :3] * (epochs[-1] - t[k1 - 1]) / (
        t[k1] - t[k1 - 1])
    np.testing.assert_allclose(dv.sum(0), whole + part, rtol=1e-12)
    assert math.isclose(dt.sum(), epochs[-1] - epochs[0], rel_tol=1e-12)


def test_pos_gps_week_and_time_of_week(tmp_path):
    sol = _solution(5)
    writers.write_pos(sol, tmp_path / "a.pos")
    writers.write_pos(sol, tmp_path / "b.pos", time_format="week")
    a, b = io.read_pos(tmp_path / "a.pos"), io.read_pos(tmp_path / "b.pos")
    np.testing.assert_allclose(a.t, b.t, atol=1e-6)
    lines = (tmp_path / "b.pos").read_text().splitlines()
    lines[-1] = "2371 604800.000" + lines[-1][15:]
    (tmp_path / "b.pos").write_text("\n".join(lines) + "\n")
    with pytest.raises(io.DataError, match="time of week"):
        io.read_pos(tmp_path / "b.pos")


def test_command_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "c.toml").write_text("gradee = 'HG1700'\n")
    imu = EXCERPT / "imu.csv"
    assert main(["process", "--imu", str(imu), "--gnss", str(EXCERPT / "gnss.pos"), "--config",
                 str(tmp_path / "c.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "unknown setting 'gradee'" in err and len(err.strip().splitlines()) == 1
    assert main(["process", "--imu", str(tmp_path / "none.csv"), "--gnss", str(EXCERPT / "gnss.pos"),
                 "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "none.csv" in capsys.readouterr().err
    assert main(["process", "--imu", str(imu), "--gnss", str(EXCERPT / "gnss.pos"), "--imu-columns", "t,ax,ay",
                 "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "columns must name" in capsys.readouterr().err
