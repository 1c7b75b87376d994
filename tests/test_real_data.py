"""Real data end to end: one minute of the rtklibexplorer drive (tests/data/drive_excerpt),
read, aligned, filtered with one 15 s GNSS outage; plus the pieces (protocol, alignment,
padding steps)."""

import dataclasses
import math
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav import io
from jaxnav.io import timeline
from jaxnav.experiments import real_data as R
from jaxnav.nav import alignment
from jaxnav.nav.attitude import euler_to_dcm, euler_to_quat
from jaxnav.nav.ins_model import InsInputs, pack
from jaxnav.nav.mechanization import NavState
from jaxnav.filters.gaussian import ekf
from jaxnav.smoothers.rts import rts

EXCERPT = Path(__file__).parent / "data" / "drive_excerpt"
DRIVE_IMU = R.DRIVE.imu_file
DS = dataclasses.replace(R.DRIVE, imu_file="imu.csv", pos_file="gnss.pos", skip_records=(0, 0))


def test_outage_protocol():
    w = timeline.outages(np.arange(0.0, 549.0, 0.25))
    assert w[0] == (40.0, 55.0) and all(b - a == 15.0 for a, b in w)
    assert all(n[0] - p[1] == 30.0 for p, n in zip(w, w[1:])) and w[-1][1] <= 548.75 - 30 < w[-1][1] + 45


def test_leveling_and_heading():
    roll, pitch = 0.03, -0.02
    f = np.asarray(euler_to_dcm(jnp.array([roll, pitch, 1.0]))).T @ np.array([0.0, 0.0, -9.8])
    assert np.allclose(alignment.level(f), (roll, pitch), atol=1e-12)
    assert math.isclose(alignment.heading_at_start(math.radians(170), math.radians(-20)), math.radians(-170))
    C = alignment.mount_dcm(*np.radians([10.0, -5.0, 30.0]))
    assert np.allclose(C @ C.T, np.eye(3), atol=1e-12)


def test_zero_length_step_is_an_identity():
    """The padding steps that align blocks with fixes leave the INS state unchanged."""
    model = R.InsModel(jnp.array([0.7, -1.8, 1600.0]), 1e-3, 1e-4)
    x = pack(NavState(jnp.asarray(0.7), jnp.asarray(-1.8), jnp.asarray(1601.0), jnp.array([3.0, -2.0, 0.1]),
                      euler_to_quat(jnp.array([0.1, -0.05, 2.0]))), jnp.full(12, 1e-3))
    z = jnp.zeros(3)
    u = InsInputs(z, z, jnp.array([0.1, 0.0, -0.098]), jnp.array([1e-3, 0.0, 0.0]), jnp.asarray(0.0), jnp.ones(3))
    assert np.allclose(model.transition(x, u), x, rtol=0, atol=1e-15)
    assert np.all(np.asarray(model.transition_cov(x, u)) == 0)


@pytest.mark.skipif(not R.DATA.exists(), reason="../shared/data/rtklib-drive-walk not present")
def test_excerpt_times_match_the_whole_log():
    whole = io.read_imu_csv(R.DATA / DRIVE_IMU, **io.RTKLIB_EXPLORER_IMU, skip_first=1, skip_last=1,
                            time_tag=io.read_tag(R.DATA / (DRIVE_IMU + ".tag")))
    part = io.read_imu_csv(EXCERPT / "imu.csv", **io.RTKLIB_EXPLORER_IMU, time_tag=io.read_tag(EXCERPT / "imu.csv.tag"))
    i = np.searchsorted(whole.t, part.t[0] - 1e-4)
    # within 1 ms: the rewritten tag's last tick is in whole milliseconds
    assert np.abs(whole.t[i:i + len(part)] - part.t).max() < 1e-3 and np.array_equal(whole.accel[i:i + len(part)], part.accel)


def _excerpt_coast(ds):
    imu, fixes = R.load(ds, EXCERPT)
    pb = R.build(ds, imu, fixes, coasts=[(20.0, 35.0)])
    res = ekf(pb.model, pb.prior, pb.ys, us=pb.us, mask=pb.mask, save_every=pb.K)
    end = int(np.flatnonzero(pb.coast[1:] == 0)[-1])
    ant = R.antenna_positions(pb.model, res.pred_mean)
    e = ant[end, :2] - pb.ned_fix[1 + end, :2]
    d2 = float(e @ np.linalg.solve(np.asarray(res.pred_cov[end, :2, :2]), e))
    return imu, fixes, pb, res, R.score(pb, ant), d2


def test_drive_excerpt_end_to_end():
    """Readers → alignment → EKF (with the non-holonomic constraint) through a 15 s coast. The
    horizontal error at the coast's end is consistent with the EKF's own predicted covariance,
    which follows from the IMU's noise figures (measured while parked) and the priors: its squared
    Mahalanobis distance stays below χ²₂'s 99% point (measured: 11.1 m, 6.2, where this coast, a
    110° turn 10 s after driving off, is among the hardest of the drive; without the constraint
    18.0 m, 7.7); with fixes (positions and velocities) the 0.25 s prediction is good to 3 cm,
    and the RTS smoother closes the coast to 0.2 m."""
    imu, fixes, pb, res, f, d2 = _excerpt_coast(DS)
    assert len(imu) == 5998 and imu.summary.skipped == [] and fixes.summary.kept == len(fixes)
    assert 5 < pb.alignment["static_s"] < 12 and abs(pb.alignment["pitch_deg"]) < 1
    sm = rts(pb.model, pb.prior, res, us=pb.us, save_every=pb.K)
    s = R.score(pb, R.antenna_positions(pb.model, sm.mean))
    assert d2 < 9.21, d2
    assert f["used_rms_h"] < 0.1 and f["used_rms_v"] < 0.1, f
    assert s["coasts"][0]["max_h"] < 0.2 * f["coasts"][0]["max_h"], (s["coasts"], f["coasts"])
    # the constraint is what shrinks the coast: without it the same coast ends much further off
    off = _excerpt_coast(dataclasses.replace(DS, nhc_sigma=None))[4]
    assert f["coasts"][0]["end_h"] < 0.75 * off["coasts"][0]["end_h"], (f["coasts"], off["coasts"])


def test_end_matching_a_real_coast():
    """End-matching the excerpt's coast to the fixes on either side of it: the corrected track
    passes through both (the first fix back lies just after the coast's last scored epoch), and
    its largest error over the coast is a fraction of the free-inertial one's."""
    _, _, pb, res, f, _ = _excerpt_coast(DS)
    em = R.end_matched(pb, res)
    sel = np.flatnonzero(pb.coast[1:] == 0)
    for k in (sel[0] - 1, sel[-1] + 1):
        np.testing.assert_allclose(em[k], pb.ned_fix[1 + k], atol=1e-9)
    outside = np.setdiff1d(np.arange(len(em)), np.arange(sel[0] - 1, sel[-1] + 2))
    np.testing.assert_array_equal(em[outside], R.antenna_positions(pb.model, res.pred_mean)[outside])
    s = R.score(pb, em)
    assert s["coasts"][0]["max_h"] < 0.5 * f["coasts"][0]["max_h"], (s["coasts"], f["coasts"])


def test_white_noise_from_the_parked_span_allan_fit():
    """The Allan fit's white terms exclude what the parked variance counts as white (vibration,
    drift): smaller densities, and no other change to the layout."""
    imu, fixes = R.load(DS, EXCERPT)
    var = R.build(DS, imu, fixes, coasts=[])
    allan = R.build(dataclasses.replace(DS, white_from="allan"), imu, fixes, coasts=[])
    assert 0 < allan.alignment["arw"] < var.alignment["arw"] and 0 < allan.alignment["vrw"] < var.alignment["vrw"]
    assert allan.K == var.K and np.array_equal(allan.mask, var.mask)
    with pytest.raises(ValueError, match="white_from"):
        R.build(dataclasses.replace(DS, white_from="psd"), imu, fixes)


def test_build_rejects_a_bad_nhc_sigma():
    imu, fixes = R.load(DS, EXCERPT)
    with pytest.raises(ValueError, match="nhc_sigma"):
        R.build(dataclasses.replace(DS, nhc_sigma=0.0), imu, fixes)


def test_nhc_observation_is_the_body_velocity_across_and_down():
    """The non-holonomic pseudo-measurement is the point's lateral and vertical velocity in body
    axes: zero when driving straight along the body's x axis, v sin(δ) for a pitch error δ."""
    point = jnp.array([0.0, 0.0, 0.65])
    model = R.InsModel(jnp.array([0.7, -1.8, 1600.0]), 1e-3, 1e-4, observe_velocity=True, nhc_point=tuple(point))
    u = InsInputs(jnp.zeros(3), jnp.zeros(3), jnp.zeros(3), jnp.zeros(3), jnp.asarray(0.01), jnp.ones(8))

    def obs(rpy, v_ned, u=u):
        x = pack(NavState(jnp.asarray(0.7), jnp.asarray(-1.8), jnp.asarray(1600.0), jnp.asarray(v_ned),
                          euler_to_quat(jnp.asarray(rpy))), jnp.zeros(12))
        return np.asarray(model.observation(x, u))

    yaw, v = 0.5, 10.0
    along = [v * math.cos(yaw), v * math.sin(yaw), 0.0]
    y = obs([0.0, 0.0, yaw], along)
    assert y.shape == (8,) and np.allclose(y[6:], 0.0, atol=1e-12)
    d = 0.01  # nose 0.01 rad up, still moving level: the body sees the velocity tilted down by δ
    assert np.allclose(obs([0.0, d, yaw], along)[6:], [0.0, v * math.sin(d)], atol=1e-12)
    w = jnp.array([0.3, 0.0, 0.0])  # rolling at 0.3 rad/s moves a point 0.65 m below sideways
    y = obs([0.0, 0.0, yaw], along, InsInputs(u.dv, w * 0.01, u.dv_prev, u.dtheta_prev, u.dt, u.sigma))
    assert np.allclose(y[6:], np.cross(np.asarray(w), np.asarray(point))[1:], atol=1e-12)


def test_velocity_observation_includes_lever_arm_rate():
    """With observe_velocity the measurement is [antenna position, v + C_nb (ω × ℓ)]."""
    lever = jnp.array([0.0, -0.5, -1.0])
    model = R.InsModel(jnp.array([0.7, -1.8, 1600.0]), 1e-3, 1e-4, lever_arm=tuple(lever), observe_velocity=True)
    q = euler_to_quat(jnp.array([0.0, 0.0, 0.5]))
    x = pack(NavState(jnp.asarray(0.7), jnp.asarray(-1.8), jnp.asarray(1600.0), jnp.array([3.0, -2.0, 0.1]), q),
             jnp.zeros(12))
    w = jnp.array([0.0, 0.0, 0.4])  # yawing at 0.4 rad/s
    u = InsInputs(jnp.zeros(3), w * 0.01, jnp.zeros(3), jnp.zeros(3), jnp.asarray(0.01), jnp.ones(6))
    y = np.asarray(model.observation(x, u))
    C = np.asarray(euler_to_dcm(jnp.array([0.0, 0.0, 0.5])))
    assert np.allclose(y[:3], C @ np.asarray(lever), atol=1e-9)  # at the origin: the lever arm in NED
    assert np.allclose(y[3:], [3.0, -2.0, 0.1] + C @ np.cross(np.asarray(w), np.asarray(lever)), atol=1e-12)
