"""Every scenario's length, duration, speed and turns match its definition; fixes have the
Table 2 noise."""

import math

import jax
import numpy as np
import pytest
from scipy import stats

from jaxnav.nav import earth, ranging
from jaxnav.nav.attitude import euler_to_dcm
from jaxnav.sim import scenarios as S


def speed(sc):
    return np.linalg.norm(np.asarray(sc.truth.v_ned), axis=1)


def horizontal_track(sc):
    tr = sc.truth
    return np.asarray(earth.ned_offset(tr.lat[0], tr.h[0], tr.lat - tr.lat[0], tr.lon - tr.lon[0], tr.h - tr.h[0]))


@pytest.fixture(scope="module")
def meander():
    return S.meander()


def test_meander(meander):
    p = meander.path
    assert p.n_turns == 18 and np.count_nonzero(np.asarray(p.turns) == 0) == 19
    np.testing.assert_allclose(speed(meander), 0.5, rtol=1e-12)
    assert 860 < p.duration < 900 and p.steps == meander.imu.dt.shape[0]
    xy = horizontal_track(meander)
    # lanes: after each turn the track is 2 m further east, and back at the same north range
    seg_end = np.round((np.asarray(p.starts) + np.asarray(p.durations)) / p.dt).astype(int)
    ends = xy[seg_end[1::2]]  # after each turn
    np.testing.assert_allclose(np.diff(ends[:, 1]), 2.0, atol=0.01)
    np.testing.assert_allclose(np.abs(xy[seg_end[::2]][:, 0] - xy[0, 0]).max(), 20.0, atol=0.01)
    np.testing.assert_allclose(xy[:, 2], 0.0, atol=1e-9)  # planar
    curved = np.asarray(meander.truth.curved)
    assert np.count_nonzero(np.diff(curved.astype(int)) == 1) == 18  # 18 curved sections


def test_cart_lab():
    sc = S.cart_lab()
    assert sc.path.n_turns == 4 and sc.marks.shape == (28,)
    np.testing.assert_allclose(sc.path.length, 27 * 0.3048, rtol=2e-3)
    np.testing.assert_allclose(speed(sc), 0.076, rtol=1e-12)
    np.testing.assert_allclose(np.diff(sc.marks), 0.3048 / 0.076, rtol=1e-3)  # ~4 s between marks
    xy = horizontal_track(sc)
    assert np.abs(xy[-1, :2]).max() < 0.05  # closed loop: 4 right-angle turns
    with pytest.raises(ValueError, match="start"):
        S.cart_lab(start=1.1)  # past the first straight's 1.04 m


@pytest.mark.parametrize("fn, length, duration, turning, turns", [
    (S.handheld_sweep, 7.2, 22.0, 5, 5), (S.handheld_swing, 5.6, 14.0, 9, 4)])  # the swing's passes are arcs
def test_handheld(fn, length, duration, turning, turns):
    sc = fn()
    assert sc.path.n_turns == turning
    np.testing.assert_allclose(sc.path.length, length, rtol=0.01)
    np.testing.assert_allclose(sc.path.duration, duration, rtol=0.01)
    # curved = heading ≥ 20° from both straights: a strict subset of the turn segments
    psi = np.asarray(sc.truth.euler[:, 2])
    curved = np.asarray(sc.truth.curved)
    in_turn = np.asarray(sc.path.curved(sc.truth.t))
    assert curved.any() and np.all(in_turn[curved]) and curved.sum() < in_turn.sum()
    assert np.count_nonzero(np.diff(curved.astype(int)) == 1) == turns
    assert np.ptp(psi) > math.pi - 1e-9


@pytest.mark.parametrize("test", sorted(S.FIELD_TESTS))
def test_field_runs(test):
    _, v, length = S.FIELD_TESTS[test]
    sc = S.field(test, rate=20.0)  # the geometry does not depend on the IMU rate
    np.testing.assert_allclose(sc.path.length, length, rtol=1e-3)
    np.testing.assert_allclose(speed(sc), v, rtol=1e-12)
    turns = np.asarray(sc.path.turns)
    straight = np.asarray(sc.path.durations)[turns == 0] * v
    assert straight.min() > 70.0 and straight.max() < 90.0  # lanes about 80 m
    np.testing.assert_allclose(turns[turns != 0], math.pi)  # every end turn a right-hand 180° turn
    ned = horizontal_track(sc)
    # the range, about 84 m × 24 m: lanes within 24 m across, the end turns' bulges beyond 84 m
    assert np.ptp(ned[:, 1]) <= 24.0 and 80.0 < np.ptp(ned[:, 0]) < 125.0
    assert S.towed_field(rate=20.0).name == "field_test2"
    assert S.cart_field(rate=20.0).path.length == pytest.approx(398.0, rel=1e-3)


def test_an_imu_away_from_the_reference_point():
    """Mechanizing the increments of an IMU mounted 0.6 m from the reference point follows
    that point's truth (lever-arm forces and the gravity change over the arm included); the
    reference's increments at the same point do not."""
    from jaxnav.nav.mechanization import NavState, mechanize

    sc = S.field(7, length=150.0)
    r = (0.3, -0.5, 0.2)

    def drift(tr, imu):
        st = mechanize(NavState(tr.lat[0], tr.lon[0], tr.h[0], tr.v_ned[0], tr.q_nb[0]), imu.dv, imu.dtheta, imu.dt)
        d = earth.ned_offset(tr.lat[1:], tr.h[1:], st.lat - tr.lat[1:], st.lon - tr.lon[1:], st.h - tr.h[1:])
        return np.linalg.norm(np.asarray(d), axis=1).max()

    tr, imu = S.imu_at(sc, r)
    assert drift(tr, imu) < 2e-4  # 0.2 mm after 79 s free-inertial through a 180° turn
    assert drift(tr, sc.imu) > 0.1  # the reference point's increments
    # the point is where the arm puts it, and moves with the body
    ref = horizontal_track(sc)
    pt = np.asarray(earth.ned_offset(sc.truth.lat[0], sc.truth.h[0], tr.lat - sc.truth.lat[0], tr.lon - sc.truth.lon[0],
                                     tr.h - sc.truth.h[0]))
    C = np.asarray(jax.vmap(euler_to_dcm)(sc.truth.euler))
    np.testing.assert_allclose(pt - ref, C @ np.asarray(r), atol=1e-5)  # NED about the start: 1e-8 per m
    tr0, imu0 = S.imu_at(sc, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(imu0.dv, sc.imu.dv, atol=1e-15)
    np.testing.assert_array_equal(tr0.curved, sc.truth.curved)


def test_static():
    sc = S.static(duration=10.0)
    assert sc.imu.dt.shape == (1000,)
    assert np.all(speed(sc) == 0.0) and not np.asarray(sc.truth.curved).any()


def test_rtk_and_total_station_noise(meander):
    sigma = ranging.rtk_sigma(baseline=5000.0)
    assert sigma == pytest.approx((0.015, 0.015, 0.025))
    f = ranging.fixes(jax.random.PRNGKey(0), meander.truth, 1.0, sigma=sigma, outages=[(100.0, 130.0)],
                      degraded=[(500.0, 600.0, 3.0)])
    tr = meander.truth
    d = np.asarray(earth.ned_offset(tr.lat[f.index], tr.h[f.index], f.lat - tr.lat[f.index],
                                    f.lon - tr.lon[f.index], f.h - tr.h[f.index]))
    z = d / np.asarray(f.sigma_ned)
    n = z.size
    lo, hi = stats.chi2.ppf([0.001, 0.999], n) / n
    assert lo < (z**2).mean() < hi
    t = np.asarray(f.t)
    np.testing.assert_allclose(np.diff(t), 1.0, atol=1e-9)
    assert not np.asarray(f.available)[(t >= 100) & (t < 130)].any() and np.asarray(f.available)[t >= 130].all()
    np.testing.assert_allclose(np.asarray(f.sigma_ned)[(t >= 500) & (t < 600)], 3 * np.array(sigma)[None].repeat(100, 0))
    assert ranging.total_station_sigma(100.0) == pytest.approx((0.0022,) * 3)
    with pytest.raises(ValueError, match="whole multiple"):
        ranging.fixes(jax.random.PRNGKey(0), tr, 0.03)


def test_camera_fixes():
    sc = S.handheld_swing()
    f = ranging.camera_fixes(jax.random.PRNGKey(1), sc.truth)
    np.testing.assert_allclose(np.diff(np.asarray(f.t)), 0.2, atol=1e-9)
    s = np.asarray(f.sigma_ned)
    assert s.min() >= 0.004 and s.max() <= 0.008


def test_swing_is_arcs_side_to_side_while_walking():
    """The report's swing: 5.6 m in 14 s, 5 passes counted straight and 4 turnarounds counted
    curved by its 20° rule, arcs bulging in the walking direction, acceleration continuous
    (the turn rates roll in: per 10 ms step it changes by a fraction of its peak, where a
    circular arc joined to a straight would jump by all of it)."""
    import math

    from jaxnav.sim import scenarios

    sc = scenarios.handheld_swing()
    assert abs(sc.path.length - 5.6) < 0.03 and abs(sc.path.duration - 14.0) < 0.05
    curved = np.asarray(sc.truth.curved)
    assert not curved[0] and not curved[-1]
    assert (np.diff(curved.astype(int)) == 1).sum() == 4  # 4 curves, hence 5 straights
    v = np.asarray(sc.truth.v_ned)
    a = np.diff(v, axis=0) / float(sc.imu.dt[0])
    assert np.abs(np.diff(a, axis=0)).max() < 0.25 * np.abs(a).max()
    north = (np.asarray(sc.truth.lat) - float(sc.truth.lat[0])) * 6.37e6
    east = (np.asarray(sc.truth.lon) - float(sc.truth.lon[0])) * 6.37e6 * math.cos(float(sc.truth.lat[0]))
    assert north[-1] > 1.0 and np.ptp(east) < 1.2  # walking north about 1.2 m, swinging about 1 m
    mid_pass = np.argmin(np.abs(sc.truth.t - 0.5 * float(sc.path.durations[0])))
    assert north[mid_pass] > 0.03  # the first pass bulges forward
