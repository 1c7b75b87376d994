"""benchmarks/peers_navigation.py: a peer that is not installed, not given or not built says so
in its row and the others still run; the table shows it, never an empty or crashed one."""

import importlib
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

BENCH = Path(__file__).parents[1] / "benchmarks"


class Column(np.lib.mixins.NDArrayOperatorsMixin):
    """An array-like that, as a pandas Series does, keeps its own type through numpy's ufuncs."""

    def __init__(self, a):
        self.a = np.asarray(a)

    def __array__(self, dtype=None, copy=None):
        return self.a

    def __array_ufunc__(self, ufunc, method, *inputs, **kw):
        return Column(getattr(ufunc, method)(*(i.a if isinstance(i, Column) else i for i in inputs), **kw))


@pytest.fixture(scope="module")
def peers():
    sys.path.insert(0, str(BENCH))
    yield importlib.import_module("peers_navigation")
    sys.path.remove(str(BENCH))


def test_missing_peers_say_why_and_the_rest_still_run(peers, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "pyins", None)  # import pyins raises ImportError
    pb = SimpleNamespace(model=SimpleNamespace(nhc_point=(0.0, 0.0, 0.65)), ds=SimpleNamespace(name="drive"))
    args = SimpleNamespace(kf_gins=tmp_path, gnss_imu=None)  # a folder with no built KF-GINS in it
    rows = peers.peer_rows(pb, None, args)
    assert set(rows) == {"pyins EKF", "pyins EKF +NHC", "KF-GINS", "GNSS_IMU"}
    assert "pyins is not installed" in rows["pyins EKF"]["not_run"]
    assert "not built" in rows["KF-GINS"]["not_run"] and str(tmp_path) in rows["KF-GINS"]["not_run"]
    assert "no checkout given" in rows["GNSS_IMU"]["not_run"]
    scored = {"rms_max_h": 2.0, "rms_end_h": 1.5, "rms_max_v": 0.5, "rms_end_v": 0.4, "used_rms_h": 0.02,
              "seconds": 3.0}
    lines = peers.table({"jaxnav EKF": scored, **rows})
    assert len(lines) == 2 + 1 + len(rows)
    assert "| jaxnav EKF | 2.00 | 1.50 | 0.50 | 2.0 | 3.0 |" in lines
    assert sum("not run:" in line for line in lines) == len(rows)


def test_a_peer_that_fails_is_reported_not_raised(peers):
    def broken(pb):
        raise RuntimeError("KF-GINS exited 1: Process time ERROR!")

    row = peers.peer_row(broken, SimpleNamespace())
    assert row["not_run"].startswith("failed: RuntimeError: KF-GINS exited 1")


def test_a_peer_trajectory_maps_to_the_antenna_at_the_fix_epochs(peers):
    """A level IMU heading east, 1 m/s, its antenna 1 m ahead: at the fix epochs the antenna is
    1 m east of the IMU's interpolated position."""
    from jaxnav.nav import earth

    lat0, lon0, h0 = np.radians(45.0), np.radians(7.0), 300.0
    fixes = SimpleNamespace(lat=np.array([lat0]), lon=np.array([lon0]), h=np.array([h0]))
    config = SimpleNamespace(antenna_lever_arm=(1.0, 0.0, 0.0), imu_lever_arm=(0.0, 0.0, 0.0))
    pb = SimpleNamespace(layout=SimpleNamespace(fixes=fixes, config=config, t=np.array([10.0, 10.5, 11.0, 12.0])))
    t = np.arange(0.0, 3.0, 0.01)
    _, N = earth.radii(lat0)
    lon = np.degrees(lon0 + t / ((N + h0) * np.cos(lat0)))
    rph = np.tile([0.0, 0.0, 90.0], (len(t), 1))
    col = Column  # a peer hands over its columns as pandas Series: ufuncs keep the wrapper
    ned = importlib.import_module("_peers").antenna_ned(pb, t, col(np.full_like(t, 45.0)), col(lon),
                                                        col(np.full_like(t, h0)), rph)
    np.testing.assert_allclose(ned, [[0.0, 1.5, 0.0], [0.0, 2.0, 0.0], [0.0, 3.0, 0.0]], atol=1e-6)


def test_survey_peers_say_why_or_score_against_the_truth(peers, tmp_path):
    """The simulated survey's peer rows: a missing peer or checkout says so; a peer that ran is
    scored against the truth over the outage (its largest and last error), and the table lists
    every row."""
    survey = importlib.import_module("_peers_survey")
    pb = SimpleNamespace(coast=np.array([-1, -1, 0, 0, -1]), coasts=[(1.0, 3.0)])  # epochs 0…4; one outage: 2, 3
    truth = np.zeros((4, 3))

    def missing(name, paths, exe):
        raise ImportError(f"No module named {name!r}", name=name)

    rows = survey.peer_rows(pb, truth, {}, None, missing)
    assert "pyins is not installed" in rows["pyins"]["not_run"]
    assert "no checkout given" in rows["KF-GINS"]["not_run"]
    assert "not built" in survey.peer_rows(pb, truth, {}, tmp_path, missing)["KF-GINS"]["not_run"]
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "KF-GINS").touch()
    ned = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 1.0], [6.0, 8.0, 2.0], [0.0, 0.0, 0.0]])
    ran = lambda name, paths, exe: {"ned": ned.copy(), "seconds": 1.5, "wall_s": 2.0, "peak_gb": 0.1}  # noqa: E731
    rows = survey.peer_rows(pb, truth, {}, tmp_path, ran)
    r = rows["KF-GINS"]
    assert r["outage_max_h"] == [10.0] and r["rms_max_h"] == 10.0 and r["rms_end_h"] == 10.0
    assert r["rms_max_v"] == 2.0 and r["used_rms_h"] is None and "ned" not in r
    data = {"duration_s": 600.0, "outages_s": [[1.0, 3.0]], "rows": {**rows, "jaxnav EKF": {**r, "used_rms_h": 0.02}},
            "command": {c: {"wall_s": w, "peak_gb": 1.0, "filter": 1.0} for c, w in (("cold", 30.0), ("warm", 20.0))},
            "nees": {k: {"mean": 3.1, "inside_95": 0.95} for k in ("all", "outages")}}
    text = survey.markdown(data)
    assert "| KF-GINS | 10.00 | 10.00 | 2.00 | — | 1.5 | 2.0 | 0.10 |" in text
    assert "| jaxnav EKF | 10.00 | 10.00 | 2.00 | 2.0 |" in text and "compiling: about 10 s" in text


def test_survey_draws_compare_paired_per_outage_and_per_draw():
    """peers_survey_seeds.compare: b − a per outage over every draw's outages, with its standard
    error, and per draw the RMS's paired reduction (positive where b is lower)."""
    sys.path.insert(0, str(BENCH))
    try:
        seeds_mod = importlib.import_module("peers_survey_seeds")
    finally:
        sys.path.remove(str(BENCH))
    a = [[1.0, 2.0], [3.0, 4.0], [2.0, 2.0]]
    b = [[0.5, 2.5], [3.0, 3.0], [1.0, 2.0]]
    seeds = [{"A": {"outage_max_h": x, "rms_max_h": float(np.sqrt(np.mean(np.square(x))))},
              "B": {"outage_max_h": y, "rms_max_h": float(np.sqrt(np.mean(np.square(y))))}} for x, y in zip(a, b)]
    r = seeds_mod.compare(seeds, "A", "B")
    d = np.subtract(b, a).ravel()
    assert r["outages"] == 6 and r["outages_b_lower"] == 3 and np.isclose(r["outage_diff_m"], d.mean())
    assert np.isclose(r["outage_diff_se_m"], d.std(ddof=1) / np.sqrt(6))
    ra, rb = (np.array([s[m]["rms_max_h"] for s in seeds]) for m in ("A", "B"))
    assert np.isclose(r["rms_reduction_pct"][0], 100 * (ra - rb).mean() / ra.mean())
    assert r["seeds_b_lower"] == 2  # draw 0: b has the larger RMS (1.80 against 1.58 m)
