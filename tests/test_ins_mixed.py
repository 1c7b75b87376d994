"""The 21-state INS as a mixed-linear model (jaxnav.nav.ins_mixed_model): its exact step is
InsModel's, its split is that step's first-order expansion, and a Rao-Blackwellized filter on
it tracks a simulated survey as well as the EKF without collapsing its weights."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.core.interval import interval, interval_data
from jaxnav.experiments import ins_study as S
from jaxnav.nav import imu as I
from jaxnav.nav.attitude import euler_to_quat, quat_to_euler
from jaxnav.nav.ins_mixed_model import ins_mixed_model
from jaxnav.nav.ins_model import InsInputs, InsModel, pack, unpack
from jaxnav.nav.mechanization import NavState

ORIGIN = (0.7, -1.8, 1600.0)
SENSOR = jnp.array([2e-3, -1e-3, 3e-3, 1e-4, -2e-4, 3e-4, 1e-5, -2e-5, 3e-5, 1e-4, 2e-4, -1e-4])


def _state_pair(split, p=(120.0, -40.0, 3.0), v=(1.5, -0.7, 0.05), eul=(0.02, -0.03, 2.5)):
    mm = ins_mixed_model(ORIGIN, 1e-3, 1e-4, 0.01, lever_arm=(0.3, -0.1, -0.5), split=split)
    lat, lon, h = mm.dynamics.geodetic(jnp.asarray(p))
    x_ins = pack(NavState(lat, lon, h, jnp.asarray(v), euler_to_quat(jnp.asarray(eul))), SENSOR)
    c = jnp.concatenate([jnp.asarray(p), jnp.asarray(v), jnp.asarray(eul), SENSOR])
    return mm, x_ins, c[jnp.asarray(mm.dynamics.order)]


U = InsInputs(jnp.array([0.02, -0.01, -0.196]), jnp.array([1e-4, -2e-4, 3e-3]), jnp.array([0.021, -0.01, -0.196]),
              jnp.array([1e-4, -2e-4, 2.9e-3]), jnp.asarray(0.02), jnp.ones(3))


@pytest.mark.parametrize("split", ["attitude", "navigation"])
def test_exact_step_is_the_ins_models(split):
    mm, x_ins, x = _state_pair(split)
    ins = InsModel(jnp.asarray(ORIGIN), 1e-3, 1e-4, lever_arm=(0.3, -0.1, -0.5))
    nav, s = unpack(ins.transition(x_ins, U))
    c = mm.canonical(mm.transition(x, U))
    assert np.allclose(c[0:3], mm.dynamics.local(nav.lat, nav.lon, nav.h), atol=1e-9)
    assert np.allclose(c[3:6], nav.v_ned, atol=1e-12) and np.allclose(c[9:], s, atol=0)
    assert np.allclose(c[6:9], quat_to_euler(nav.q_nb), atol=1e-12)
    h, C = mm.measurement(mm.split(x)[0])
    assert np.allclose(h + C @ mm.split(x)[1], ins.observation(x_ins, U), atol=1e-9)


def test_split_is_the_first_order_expansion():
    """f + A x_l reproduces the exact step: what is left is second order in the linear part,
    at 120 m from the origin and 1.5 m/s the longitude rate's dependence on latitude,
    v·(p/R)·Δt ≈ 2e-7 m per 20 ms step (1e-5 m over a 1 s interval, 1000× below an RTK fix)."""
    mm, _, x = _state_pair("attitude")
    xn, xl = mm.split(x)
    fn, An, fl, Al = mm.parts(xn, U)
    exact = mm.transition(x, U)
    assert np.abs(fn + An @ xl - exact[:3]).max() < 1e-9  # rad
    assert np.abs(fl + Al @ xl - exact[3:]).max() < 5e-7  # m, m/s


def test_interval_split_along_a_reference_path():
    """interval_noise(..., jacobian=True), the RBUPF's fast path: along the particle's own path the
    split is the per-particle one to rounding; from a reference 1 mrad and 0.5 m/s away (more
    than a cloud's spread) f + A x_l still predicts the exact 1 s interval within 1e-7 rad,
    5e-5 m and 1e-5 m/s (the per-particle split's own first-order error: 4e-9 rad, 1.2e-5 m,
    4e-7 m/s; an RTK fix: 1e-2 m)."""
    mm, _, x = _state_pair("attitude")
    im = interval(mm)
    ub = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (50,) + jnp.shape(a)), U)
    xn, xl = mm.split(x)
    exact = im.transition(x, ub)
    own = im.linear_parts(xn, ub)
    x0 = x.at[mm.dn:].set(0.0)

    def shared(ref):
        inputs = jn.interval_noise(mm, ref[None], jax.tree_util.tree_map(lambda a: a[None], ub), jacobian=True)
        return im.linear_parts(xn, jax.tree_util.tree_map(lambda a: a[0], inputs))

    for a, b in zip(shared(x0), own):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    fn, An, fl, Al, *_ = shared(x0.at[:3].add(1e-3).at[6:9].add(0.5))  # attitude first in this split, then p, v
    d = np.abs(np.asarray(jnp.concatenate([fn + An @ xl, fl + Al @ xl]) - exact))
    assert d[:3].max() < 1e-7 and d[3:6].max() < 5e-5 and d[6:9].max() < 1e-5 and d[9:].max() == 0, d


def test_rao_blackwellized_filter_tracks_the_survey():
    """One 180° turn of the report's meander (86 s, HG1700, 1 Hz RTK fixes): the RBPF with the
    attitude sampled (20 particles) is within 20 % of the EKF's post-fix error and keeps its
    effective sample size (measured: 1.42 cm against 1.38 cm, mean ESS 13 of 20), and so is the
    RBUPF with its split along the EKF's path. The plain UPF on the same model collapses (ESS 1
    at every fix: benchmarks/particles_ins_weights.py)."""
    cfg = S.StudyConfig(scenario_kwargs={"turns": 1})
    setup = S.prepare(cfg)
    prior, ys, us, _ = S.simulate_run(jax.random.key(3), setup)
    ek = S.run_filter(setup, cfg.method("EKF"), prior, ys, us)
    e_ekf = np.asarray(S.position_errors(setup, ek.mean, setup.fix_index))
    grade, tr = I.GRADES[cfg.grade], setup.truth
    mm = ins_mixed_model((tr.lat[0], tr.lon[0], tr.h[0]), grade.vrw, grade.arw, setup.sigma,
                         dt=float(setup.imu.dt[0]))
    yb, ub, mb = interval_data(setup.K, ys, us, setup.step_mask)
    r = jn.rbpf(interval(mm), mm.from_ins(prior), yb, key=jax.random.key(1), num_particles=20, us=ub, mask=mb)
    truth = jax.vmap(lambda k: mm.dynamics.local(tr.lat[k], tr.lon[k], tr.h[k]))(setup.fix_index)
    e = np.linalg.norm(np.asarray(mm.position(r.mean) - truth), axis=1)
    assert e.mean() < 1.2 * e_ekf.mean(), (e.mean(), e_ekf.mean())
    assert float(np.mean(r.ess)) > 8, float(np.mean(r.ess))
    # The RBUPF on the fast path (the split along the EKF's path), as the particle guide runs it.
    refs = jax.vmap(mm.state_from_ins)(jnp.concatenate([prior.mean[None], ek.mean[:-1]]))
    shared = jn.interval_noise(mm, refs, ub, jacobian=True)
    r = jn.rbupf(interval(mm), mm.from_ins(prior), yb, key=jax.random.key(1), num_particles=20, us=shared, mask=mb)
    e = np.linalg.norm(np.asarray(mm.position(r.mean) - truth), axis=1)
    assert e.mean() < 1.2 * e_ekf.mean(), (e.mean(), e_ekf.mean())
    assert float(np.median(r.ess)) > 8, float(np.median(r.ess))


def test_bad_arguments_name_themselves():
    for kw, name in (({"fix_sigma": 0.0}, "fix_sigma"), ({"vrw": float("nan")}, "vrw"), ({"split": "x"}, "split"),
                     ({"lever_arm": (0.0, 1.0)}, "lever_arm")):
        args = {"vrw": 1e-3, "fix_sigma": 0.01} | kw
        with pytest.raises(ValueError, match=name):
            ins_mixed_model(ORIGIN, args.pop("vrw"), 1e-4, args.pop("fix_sigma"), **args)
