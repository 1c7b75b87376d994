"""Why the unscented particle filters' weights collapse on the INS, and which particle filter holds (issue 39).

    python benchmarks/particles_ins_weights.py [--runs 20] [--pf-runs 4] [--particles 200] [--quick]

The meander of the simulation study (HG1700 at 50 Hz, Gaussian IMU noise, RTK fixes over a 1 km
baseline; ``--mech-turns`` 4 turns for section 1, the full 18 for section 2). Every full-state particle filter runs on the fix-to-fix
interval model with the sensor errors random-walking by their 1σ over ``drift`` seconds
(``ins_study.drifting_model``; 3600 s in the study) and each interval's noise Q_int fixed along
the EKF's path (``jaxnav.interval_noise``).

1. The mechanism, on one run's data at 1 s fixes: the ratio of the covariance the particles carry
   into an interval (the EKF's P⁺, which the UPF's per-particle UKFs track) to the interval's
   own noise Q_int, per direction (the geometric mean over the navigation states and over the
   sensor errors, median over the fixes), beside the median effective sample size at the fixes
   of van der Merwe's UPF (``covariance='particle'``, weight p(y|x')p(x'|x)/q(x')) and of the
   locally optimal proposal (``covariance='transition'``, q from N(f(xᵢ), Q_int), weight ≈ the
   predictive likelihood), with the drift time scaled (Q's random walks x1, x100, x10⁴), N
   varied, and the UPF's sigma points through every IMU step against the interval's combined
   step.
2. The candidates side by side on paired runs at 1 s and 5 s fixes: the UKF, the UPF, the
   optimal-form proposal, and the Rao-Blackwellized UPF with the attitude sampled (position,
   velocity and the 12 sensor errors in each particle's Kalman filter;
   ``jaxnav.nav.ins_mixed_model``, split 'attitude') and with the navigation states sampled
   (the report's split, the sensor errors linear); the UKF and the attitude-split RBUPF on
   ``--runs``, the others on the first ``--pf-runs``. The RBUPFs take their split's A's and
   noise from the EKF's path (``interval_noise(..., jacobian=True)``), each particle its own
   K plain steps. Scores: the median ESS / N at the fixes, the
   std of the 3-D position error predicted just before each fix over the curved and the
   straight fixes (the report's score), its paired change against the UKF (mean ± s.e. over
   runs), and the mean north/east/down error.

Writes benchmarks/results/particles_ins_weights/particles_ins_weights.{md,json}.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import Report, parse_with_out, pct, record_wall  # noqa: E402
from _ins_particles_report import ALPHA, predicted  # noqa: E402
from jaxnav.core.interval import blocks_of  # noqa: E402
from jaxnav.core.montecarlo import run_keys, worker_pool  # noqa: E402
from jaxnav.core.sigma_points import ScaledSigmaPoints  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402
from jaxnav.nav.ins_mixed_model import ins_mixed_model  # noqa: E402

DRIFTS = (3600.0, 36.0, 0.36)  # Q's random walks x1, x100, x10⁴
KINDS = ("UKF", "UPF", "UPF-transition", "RBUPF-attitude", "RBUPF-navigation")
FULL = ("UKF", "RBUPF-attitude")  # on all --runs


@dataclass(frozen=True)
class Filter:
    """One run of one filter for the shared Monte Carlo runner (``kind`` one of :data:`KINDS`;
    ``n`` particles; ``drift`` [s] the sensor errors' 1σ drift time; ``block``: the UPF's sigma
    points through the interval's combined step). Returns the pre-fix NED errors (J, 3) [m] and
    the ESS at the fixes (J,) (ones for the UKF). ``mixed``: the INS as a mixed-linear model
    per split (built outside the traced run)."""

    kind: str
    n: int = 0
    drift: float = 3600.0
    block: bool = True

    def __call__(self, key, setup, mixed):
        prior, ys, us, _ = S.simulate_run(key, setup)
        K = setup.K
        yb, ub, mb = ys[K - 1::K], blocks_of(K, us), setup.step_mask[K - 1::K]
        rule = ScaledSigmaPoints(alpha=ALPHA)
        pf_key = jax.random.fold_in(key, 7)
        J = setup.fix_index.shape[0]
        if self.kind == "UKF":
            r = S.run_filter(setup, S.FILTERS["UKF"](ALPHA), prior, ys, us)
            return {"ned": S.ned_errors(setup, r.pred_mean, setup.fix_index), "ess": jnp.ones(J)}
        ekf = S.run_filter(setup, S.FILTERS["EKF"](), prior, ys, us)
        refs = jnp.concatenate([prior.mean[None], ekf.mean[:-1]])
        if self.kind.startswith("RBUPF"):
            mm, tr = mixed[self.kind.split("-")[1]], setup.truth
            im, pr = jn.interval(mm), mm.from_ins(prior)
            # The split's A's and the interval noise along the EKF's path (interval_noise(jacobian=True)).
            shared = jn.interval_noise(mm, jax.vmap(mm.state_from_ins)(refs), ub,
                                       jacobian=True)
            truth = jax.vmap(lambda k: mm.dynamics.local(tr.lat[k], tr.lon[k], tr.h[k]))(setup.fix_index)
            r = jn.rbupf(im, pr, yb, key=pf_key, num_particles=self.n, us=shared, mask=mb, sigma_points=rule)
            return {"ned": mm.position(predicted(im, pr.mean, r.mean, ub)) - truth, "ess": r.ess}
        model = S.drifting_model(setup, self.drift)
        inputs = jn.interval_noise(model, refs, ub)
        im = jn.interval(model)
        common = dict(key=pf_key, num_particles=self.n, us=inputs, mask=mb, sigma_points=rule)
        if self.kind == "UPF":
            r = jn.upf(im, prior, yb, block=K if self.block else False, **common)
        else:
            r = jn.upf(im, prior, yb, covariance="transition", **common)
        return {"ned": S.ned_errors(setup, predicted(im, prior.mean, r.mean, inputs), setup.fix_index), "ess": r.ess}


def mechanism(setup: S.Setup, N: int, say) -> list:
    """Section 1 on one run's data: per drift time, the ratios P⁺_jj / Q_int,jj (the geometric mean
    over the navigation states (9) and over the sensor errors (12), median over the fixes) and
    the median ESS / N at the fixes of each proposal. The drift is a leaf of the model, so each
    (proposal, N) compiles once."""
    prior, ys, us, _ = S.simulate_run(jax.random.PRNGKey(100), setup)
    K = setup.K
    yb, ub, mb = ys[K - 1::K], blocks_of(K, us), setup.step_mask[K - 1::K]
    ekf = S.run_filter(setup, S.FILTERS["EKF"](), prior, ys, us)
    P = np.diagonal(np.asarray(jnp.concatenate([prior.cov[None], ekf.cov[:-1]])), axis1=1, axis2=2)
    refs = jnp.concatenate([prior.mean[None], ekf.mean[:-1]])
    rule = ScaledSigmaPoints(alpha=ALPHA)
    rows = []
    for drift in DRIFTS:
        model = S.drifting_model(setup, drift)
        inputs = jn.interval_noise(model, refs, ub)
        r = np.log10(P / np.diagonal(np.asarray(inputs.Q), axis1=1, axis2=2))
        ratio = {"navigation": float(10 ** np.median(r[:, :9].mean(1))), "sensors": float(10 ** np.median(r[:, 9:].mean(1)))}
        plan = [("UPF", n, dict(block=K)) for n in ((N // 2, N, 2 * N) if drift == DRIFTS[0] else (N,))]
        plan += [("UPF-transition", N, dict(covariance="transition"))]
        if drift == DRIFTS[0]:
            plan += [("UPF per step", N // 2, {})]
        for name, n, kw in plan:
            res = jn.upf(jn.interval(model), prior, yb, key=jax.random.PRNGKey(7), num_particles=n, us=inputs, mask=mb,
                         sigma_points=rule, **kw)
            frac = float(np.median(np.asarray(res.ess)) / n)
            rows.append({"drift_s": drift, **ratio, "filter": name, "n": n, "ess_fraction": frac})
            say(f"{drift:>10g}s {ratio['navigation']:>9.3g} {ratio['sensors']:>12.3g} {name:>24} {n:>5} {frac:>7.1%}")
    return rows


def run(setup, runs: int, filt: Filter, workers: int, pool) -> dict:
    keys = np.asarray(jax.random.split(jax.random.PRNGKey(100), runs))
    g, tr = setup.grade, setup.truth
    mixed = {split: ins_mixed_model((tr.lat[0], tr.lon[0], tr.h[0]), g.vrw, g.arw, setup.sigma,
                                    dt=float(setup.imu.dt[0]), split=split) for split in ("attitude", "navigation")}
    res, timing = run_keys(filt, (setup, mixed), keys, chunk=1, progress=False, workers=workers, pool=pool)
    ned, ess = np.asarray(res["ned"]), np.asarray(res["ess"])
    d = np.linalg.norm(ned, axis=-1)
    curved = np.asarray(setup.curved, bool)
    return {"ess_fraction": float(np.median(ess) / max(filt.n, 1)), "ess_min": float(ess.min()),
            "std_curved": d[:, curved].std(axis=1, ddof=1).tolist(), "std_straight": d[:, ~curved].std(axis=1, ddof=1).tolist(),
            "mean_ned": ned.mean(axis=1).tolist(), "compile_s": timing.compile_s, "run_s": timing.run_s}


def mean_se(values: list) -> tuple[float, float]:
    v = np.asarray(values)
    return float(v.mean()), metrics.standard_error(v)


def paired(a: list, b: list) -> tuple[float, float]:
    """(mean, s.e.) over runs of the relative change a/b − 1 in percent."""
    return mean_se(100 * (np.asarray(a) / np.asarray(b) - 1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="paired runs of the UKF and the RBUPF (attitude split)")
    ap.add_argument("--pf-runs", type=int, default=4, help="the first runs, for the other particle filters")
    ap.add_argument("--turns", type=int, default=18, help="meander turns of section 2 (18: the study's full survey)")
    ap.add_argument("--mech-turns", type=int, default=4, help="meander turns of section 1")
    ap.add_argument("--particles", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="2 turns, 2 runs, 50 particles (a smoke run)")
    args, folder = parse_with_out(ap, argv, __file__)
    if args.quick:
        args.turns, args.mech_turns, args.runs, args.pf_runs, args.particles = 2, 2, 2, 2, 50
    t0 = time.time()
    say, out = Report(), {"args": vars(args)}
    N = args.particles
    with worker_pool(args.workers) if args.workers > 1 else _no_pool() as pool:
        def study(dt, turns):
            return S.prepare(S.StudyConfig(interval=dt, baseline=1000.0, alpha=ALPHA, scenario_kwargs={"turns": turns}))

        st = study(1.0, args.mech_turns)
        say("HG1700 at 50 Hz, Gaussian IMU noise, RTK fixes over a 1 km baseline")
        say(f"\n1. Mechanism (run 1, 1 s fixes, a {args.mech_turns}-turn meander of {st.T * float(st.imu.dt[0]):.0f} s): "
            "the covariance carried into an interval over the interval's own noise, and the ESS")
        say(f"{'drift time':>11} {'P/Q nav':>9} {'P/Q sensors':>12} {'proposal':>24} {'N':>5} {'ESS/N':>7}")
        out["mechanism"] = mechanism(st, N, say)
        setups = {dt: study(dt, args.turns) for dt in (1.0, 5.0)}
        say(f"\n2. Candidates on the {args.turns}-turn meander ({setups[1.0].T * float(setups[1.0].imu.dt[0]):.0f} s), "
            f"{args.runs} paired runs (UKF, RBUPF-attitude; the others the first {args.pf_runs}), N = {N}: median ESS/N at the fixes; std of the pre-fix 3-D error "
            "[cm] (run mean ± s.e.); its paired change against the UKF; mean N/E/D error [cm]")
        cand = out["candidates"] = {}
        for dt, setup in setups.items():
            rows = cand[f"{dt:g}s"] = {k: run(setup, args.runs if k in FULL else args.pf_runs,
                                              Filter(k, 0 if k == "UKF" else N), args.workers, pool) for k in KINDS}
            say(f"\n{dt:g} s fixes")
            ukf = rows["UKF"]
            for k, r in rows.items():
                (c, c_se), (s, s_se) = (mean_se(r[f"std_{p}"]) for p in ("curved", "straight"))
                n = len(r["std_curved"])  # paired on the first n runs
                vs = "" if k == "UKF" else (f"  vs UKF curved {pct(paired(r['std_curved'], ukf['std_curved'][:n]))}, "
                                            f"straight {pct(paired(r['std_straight'], ukf['std_straight'][:n]))}")
                mean = 100 * np.mean(r["mean_ned"], axis=0)
                say(f"{k:>17}: ESS/N {r['ess_fraction']:5.1%}  curved {100 * c:6.2f} ± {100 * c_se:.2f}  "
                    f"straight {100 * s:6.2f} ± {100 * s_se:.2f}{vs}  mean NED "
                    f"{mean[0]:+.2f} {mean[1]:+.2f} {mean[2]:+.2f}; {r['run_s'] * min(args.workers, n) / n:.0f} s/run")
    wall = time.time() - t0
    say.write(folder, "particles_ins_weights", "Particle filters on the INS: weights and candidates", out)
    record_wall(folder, __file__, wall, args.quick)


class _no_pool:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


if __name__ == "__main__":
    main()
