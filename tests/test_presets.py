"""The navigation peers' conventions as process settings (jaxnav.process.presets, ``jaxnav
preset``): a KF-GINS configuration in jaxnav's units, its file layouts read as the same log, and
bad configurations refused by name."""

import math
from pathlib import Path
import warnings

import jax
import numpy as np
import pytest

from jaxnav.cli import main
from jaxnav.nav.imu import DEG, GRADES
from jaxnav.process import GnssFormat, ImuFormat, load_config, process, read_logs
from jaxnav.process.presets import MGAL, NOT_ESTIMATED, PPM, from_kf_gins, pyins_config
from jaxnav.sim.survey import vehicle_survey, write_logs

from test_process import _truth_errors


def kf_gins_yaml(**extra) -> str:
    """A KF-GINS configuration: HG1700-like noise in its units, its optional entries from extra."""
    lines = ["imupath: imu.txt", "gnsspath: gnss.txt", "outputpath: .", "imudatalen: 7", "imudatarate: 100",
             "starttime: 0", "endtime: -1", "initpos: [30.0, 114.0, 20.0]", "initvel: [0, 0, 0]",
             "initposstd: [0.05, 0.05, 0.1]", "initvelstd: [0.05, 0.05, 0.05]",
             "imunoise:", "  arw: [0.1, 0.12, 0.1]", "  vrw: [0.06, 0.06, 0.07]", "  gbstd: [1.0, 1.0, 1.0]",
             "  abstd: [100.0, 100.0, 100.0]", "  gsstd: [150.0, 150.0, 150.0]", "  asstd: [300.0, 300.0, 300.0]",
             "  corrtime: 2.0", "antlever: [0.5, 0.0, -1.2]"]
    return "\n".join(lines + [f"{k}: {v}" for k, v in extra.items()]) + "\n"


def test_kf_gins_configuration_in_jaxnav_units(tmp_path):
    path = tmp_path / "kf.yaml"
    path.write_text(kf_gins_yaml(initatt="[1.0, -2.0, 185.0]", initattstd="[0.1, 0.2, 3.0]", initbgstd="[2, 2, 2]"))
    cfg = from_kf_gins(path)
    walk = math.sqrt(2.0 / (2.0 * 3600.0))  # Gauss-Markov σ over τ = 2 h -> the random walk of its driving noise
    expected = dict(arw=0.12 * DEG / 60.0, vrw=0.07 / 60.0, gyro_bias_sigma=2.0 * DEG / 3600.0,
                    accel_bias_sigma=100.0 * MGAL, gyro_sf_sigma=150.0 * PPM, accel_sf_sigma=300.0 * PPM,
                    gyro_bias_rw=1.0 * DEG / 3600.0 * walk, accel_bias_rw=100.0 * MGAL * walk, heading_sigma_deg=3.0)
    for name, value in expected.items():
        assert math.isclose(getattr(cfg, name), value, rel_tol=1e-12), name
    assert cfg.init_sigma[2] == 0.2 and cfg.alignment == "given" and cfg.initial_attitude_deg == (1.0, -2.0, 185.0)
    assert cfg.antenna_lever_arm == (0.5, 0.0, -1.2) and cfg.imu_lever_arm == (0.0, 0.0, 0.0)
    # Its conventions: position updates only, no constraints, the covariance at every IMU step.
    assert (not cfg.use_velocity and cfg.nhc_sigma is None and cfg.zupt_sigma is None
            and cfg.covariance_rate == "imu" and cfg.output_point == "imu")
    # What jaxnav cannot carry over is said, not dropped silently.
    path.write_text(kf_gins_yaml(initgyrbias="[10, 0, 0]", odometer="true"))
    with pytest.warns(UserWarning) as record:
        from_kf_gins(path, outages="protocol")
    said = " ".join(str(w.message) for w in record)
    assert "initgyrbias" in said and "odometer" in said


def test_preset_command_writes_settings_that_load_back(tmp_path, capsys):
    (tmp_path / "kf.yaml").write_text(kf_gins_yaml())
    assert main(["preset", "kf-gins", str(tmp_path / "kf.yaml"), "--out", str(tmp_path / "kf.toml")]) == 0
    assert load_config(tmp_path / "kf.toml") == from_kf_gins(tmp_path / "kf.yaml")
    assert main(["preset", "pyins", "--out", str(tmp_path / "pyins.toml")]) == 0
    cfg = load_config(tmp_path / "pyins.toml")
    assert cfg == pyins_config() and cfg.gyro_sf_sigma == NOT_ESTIMATED and cfg.nhc_sigma is None
    for argv, said in ((["preset", "kf-gins"], "needs its YAML"), (["preset", "pyins", "x.yaml"], "no configuration"),
                       (["preset", "kf-gins", str(tmp_path / "none.yaml")], "none.yaml")):
        assert main(argv) == 2
        assert said in capsys.readouterr().err
    for text, said in (("imupath: a\n", "no imunoise"), (kf_gins_yaml().replace("corrtime: 2.0", "corrtime: 0"),
                                                         "corrtime"),
                       (kf_gins_yaml().replace("arw: [0.1, 0.12, 0.1]", "arw: [0.1, 0.1]"), "arw"),
                       ("imunoise: {arw: [1, 1, 1]\n", "not valid YAML")):
        (tmp_path / "bad.yaml").write_text(text)
        assert main(["preset", "kf-gins", str(tmp_path / "bad.yaml")]) == 2
        assert said in capsys.readouterr().err


def test_kf_gins_file_layouts_read_as_the_same_log(tmp_path):
    """A survey logged as increments, written in KF-GINS's layouts (t dθ dv; t lat lon h σ,
    whitespace, no header) and processed with the preset, gives the solution the same log gives
    from jaxnav's CSV layouts under the same settings; and it tracks the truth through a coast."""
    sc = vehicle_survey(static=20.0, blocks=1, side=80.0)
    paths = write_logs(tmp_path, sc, "HG1700", jax.random.PRNGKey(5), increments=True, antenna=(0.5, 0.0, -1.2))
    imu = np.loadtxt(paths["imu"], delimiter=",", skiprows=1)  # t dv(3) dθ(3)
    gnss = np.loadtxt(paths["gnss"], delimiter=",", skiprows=1)
    np.savetxt(tmp_path / "imu.txt", np.column_stack([imu[:, 0], imu[:, 4:7], imu[:, 1:4]]), fmt="%.17g")
    np.savetxt(tmp_path / "gnss.txt", gnss[:, :7], fmt="%.17g")
    g = GRADES["HG1700"]
    noise = {"arw": g.arw / DEG * 60.0, "vrw": g.vrw * 60.0, "gbstd": g.gyro_bias / DEG * 3600.0,
             "abstd": g.accel_bias / MGAL, "gsstd": g.gyro_sf / PPM, "asstd": g.accel_sf / PPM}
    text = kf_gins_yaml()
    for key, value in noise.items():
        text = text.replace(next(line for line in text.splitlines() if line.startswith(f"  {key}:")),
                            f"  {key}: [{value!r}, {value!r}, {value!r}]")
    (tmp_path / "kf.yaml").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing of this configuration is dropped
        cfg = from_kf_gins(tmp_path / "kf.yaml", outages=((25.0, 45.0),))
    ours = cfg.replace(imu_format=ImuFormat(columns=("t", "dvx", "dvy", "dvz", "dthx", "dthy", "dthz")),
                       gnss_format=GnssFormat(columns=("t", "lat", "lon", "h", "sdn", "sde", "sdd") + ("_",) * 6))
    a = process(*read_logs(tmp_path / "imu.txt", tmp_path / "gnss.txt", cfg), cfg)
    b = process(*read_logs(paths["imu"], paths["gnss"], ours), ours)
    for sa, sb in ((a.filter, b.filter), (a.smoother, b.smoother)):
        np.testing.assert_allclose(sa.lat, sb.lat, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sa.h, sb.h, rtol=0, atol=1e-6)
    # Against the truth (the IMU's position): within the filter's own 99.9 % ellipsoid at every
    # epoch, the coast's included, and the coast's error larger than the aided error.
    truth = np.loadtxt(paths["truth"], delimiter=",", skiprows=1)
    sol = a.filter
    e, nees, _ = _truth_errors(sol, truth)
    assert nees.max() < 16.27, nees.max()  # χ²₃ 99.9 % point
    coast = (sol.t - sol.t[0] > 25.0) & (sol.t - sol.t[0] <= 45.0)
    horizontal = np.linalg.norm(e[:, :2], axis=1)
    assert horizontal[coast].max() > 5 * np.median(horizontal[~coast])


def test_example_settings_load():
    """The shipped TOMLs (examples/) are settings the command accepts."""
    folder = Path(__file__).resolve().parents[1] / "examples"
    tomls = sorted(folder.glob("*.toml"))
    assert {"kf_gins_dataset.toml", "pyins.toml"} <= {p.name for p in tomls}
    for path in tomls:
        load_config(path)
    assert load_config(folder / "kf_gins_dataset.toml").covariance_rate == "imu"
