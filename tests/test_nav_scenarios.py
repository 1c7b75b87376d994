"""Every scenario's length, duration, speed and turns match its definition; fixes have the
Table 2 noise."""

import math

import jax
import numpy as np
import pytest
from scipy import stats

from jaxnav.nav import earth, ranging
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


@pytest.mark.parametrize("fn, length, duration, turns", [
    (S.handheld_sweep, 7.2, 22.0, 5), (S.handheld_swing, 5.6, 14.0, 4)])
def test_handheld(fn, length, duration, turns):
    sc = fn()
    assert sc.path.n_turns == turns
    np.testing.assert_allclose(sc.path.length, length, rtol=0.01)
    np.testing.assert_allclose(sc.path.duration, duration, rtol=0.01)
    # curved = heading ≥ 20° from both straights: a strict subset of the turn segments
    psi = np.asarray(sc.truth.euler[:, 2])
    curved = np.asarray(sc.truth.curved)
    in_turn = np.asarray(sc.path.curved(sc.truth.t))
    assert curved.any() and np.all(in_turn[curved]) and curved.sum() < in_turn.sum()
    assert np.count_nonzero(np.diff(curved.astype(int)) == 1) == turns
    assert np.ptp(psi) > math.pi - 1e-9


@pytest.mark.parametrize("fn, length, v", [(S.towed_field, 2016.0, 1.85), (S.cart_field, 398.0, 0.95)])
def test_field_runs(fn, length, v):
    sc = fn()
    np.testing.assert_allclose(sc.path.length, length, rtol=1e-3)
    np.testing.assert_allclose(speed(sc), v, rtol=1e-12)
    straight = np.asarray(sc.path.durations)[np.asarray(sc.path.turns) == 0] * v
    assert straight.min() > 50.0  # long straights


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
