"""The adaptation methods side by side on models that are not random walks, and their cost.

    python benchmarks/adaptive_methods.py [--runs 16] [--quick]

Models: a constant-velocity target behind 1 m position fixes (EKF), a coordinated turn behind
range-bearing fixes (EKF and UKF), both 400 steps (jaxnav.sim.targets), and the 21-state INS
of the simulation study with 1 s RTK fixes (EKF at 50 Hz, a 340 s meander). Each is given a
wrong Q (x 0.01, x 100) or R (x 10, x 0.1); the constant-velocity target also both at once with
fixes at alternating 1 and 5 s intervals. Methods: the plain filter; the report's covariance
matching (``CovarianceMatching``, Q̂ = K Ĉ Kᵀ, window 20); the same with ``q_mask='model'``;
Sage-Husa with a forgetting factor of 0.98 (``SageHusa``); ``ScaleMatching`` (the default). Score: the NEES averaged over runs and the second half of the
run, against the 95 % band of that statistic for a consistent filter, χ²(n·runs)/runs. On the
INS, also ScaleMatching's ``hedge`` (0, 0.5, 1) from Q x 1 and Q x 0.01, and each method's
step cost beside the plain filter's (vmapped runs, called alternately; target ≤ 1.3x).

Writes ``benchmarks/results/adaptive_methods/adaptive_methods.{md,json}``.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from _common import Report, parse_with_out, timed_alternately  # noqa: E402
import jaxnav as jn  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments.metrics import nees as ins_nees  # noqa: E402
from jaxnav.nav.ins_model import InsModel  # noqa: E402
from jaxnav.sim.targets import constant_velocity, coordinated_turn  # noqa: E402

CASES = [(0.01, 1.0, "Q"), (100.0, 1.0, "Q"), (1.0, 10.0, "R"), (1.0, 0.1, "R")]


def methods(adapt: str) -> dict:
    out = {"plain": None, "report (K C Kᵀ)": jn.CovarianceMatching(adapt=adapt)}
    if adapt != "R":
        out["report, q_mask=model"] = jn.CovarianceMatching(adapt=adapt, q_mask="model")
    out["Sage-Husa (b 0.98)"] = jn.SageHusa(adapt=adapt)
    out["ScaleMatching"] = jn.ScaleMatching(adapt=adapt)
    return out


def band(n: int, runs: int) -> tuple[float, float]:
    return tuple(float(v) for v in stats.chi2.ppf([0.025, 0.975], n * runs) / runs)


def verdict(value: float, lo: float, hi: float) -> str:
    if not np.isfinite(value) or value < 0:  # NaN, or a covariance no longer positive definite
        return "diverged"
    return "in band" if lo < value < hi else ("overconfident" if value >= hi else "underconfident")


def target_rows(say, name, target, runs, steps, lin, mask=None, cases=CASES):
    xs, ys = target.simulate(jax.random.PRNGKey(0), runs, steps)
    n = target.Q.shape[0]
    lo, hi = band(n, runs)
    rows = []
    for q, r, adapt in cases:
        for label, ad in methods(adapt).items():
            model = target.model(q, r)

            def run(y, ad=ad, model=model):
                if ad is None:
                    return jn.gaussian_filter(model, target.prior, y, method=lin, mask=mask)
                return jn.adaptive_filter(model, target.prior, y, method=lin, adaptive=ad, mask=mask)

            res = jax.jit(jax.vmap(run))(ys)
            e = xs - res.mean
            ne = jnp.einsum("rti,rtij,rtj->rt", e, jnp.linalg.inv(res.cov), e)[:, steps // 2:]
            value = float(jnp.nanmean(ne)) if bool(jnp.all(jnp.isfinite(ne))) else float("nan")
            rows.append({"model": name, "q": q, "r": r, "adapt": adapt, "method": label, "nees": value,
                         "band": [lo, hi], "verdict": verdict(value, lo, hi)})
            say(f"{name:28s} Q x{q:<6g} R x{r:<5g} {label:22s} NEES {value:12.4g}  [{lo:.2f}, {hi:.2f}] "
                f"{rows[-1]['verdict']}")
    return rows


def ins_case(st, q, r):
    g = st.grade
    return InsModel(st.model.origin, np.sqrt(q) * g.vrw, np.sqrt(q) * g.arw), np.sqrt(r)


def ins_rows(say, st, runs, cases=CASES, hedges=(0.0, 0.5, 1.0)):
    keys = jax.random.split(jax.random.PRNGKey(7), runs)
    lo, hi = band(21, runs)

    def score(q, r, ad):
        def one(key):
            prior, ys, us, sensor = S.simulate_run(key, st)
            model, s = ins_case(st, q, r)
            us = eqx.tree_at(lambda u: u.sigma, us, us.sigma * s)
            if ad is None:
                res = jn.gaussian_filter(model, prior, ys, method=jn.Extended(), us=us, mask=st.step_mask,
                                         save_every=st.K)
            else:
                res = jn.adaptive_filter(model, prior, ys, method=jn.Extended(), adaptive=ad, us=us,
                                         mask=st.step_mask, save_every=st.K)
            return ins_nees(st, res, sensor)

        ne = np.asarray(jax.jit(jax.vmap(one))(keys))
        ne = ne[:, ne.shape[1] // 2:]
        return float(ne.mean()) if np.all(np.isfinite(ne)) else float("nan")

    rows = []
    for q, r, adapt in cases:
        for label, ad in methods(adapt).items():
            v = score(q, r, ad)
            rows.append({"model": "INS, 21 states (EKF)", "q": q, "r": r, "adapt": adapt, "method": label, "nees": v,
                         "band": [lo, hi], "verdict": verdict(v, lo, hi)})
            say(f"{'INS, 21 states (EKF)':28s} Q x{q:<6g} R x{r:<5g} {label:22s} NEES {v:12.4g}  [{lo:.2f}, {hi:.2f}] "
                f"{rows[-1]['verdict']}")
    hedge = []
    for q in (1.0, 0.01):
        for h in hedges:
            v = score(q, 1.0, jn.ScaleMatching(hedge=h))
            hedge.append({"q": q, "hedge": h, "nees": v, "band": [lo, hi]})
            say(f"INS, ScaleMatching(hedge={h:g}) from Q x{q:g}: NEES {v:.2f} [{lo:.2f}, {hi:.2f}]")
    return rows, hedge


def step_costs(say, st, runs, calls):
    """Seconds per vmapped call: the plain EKF and each method's AEKF on the same INS data."""
    keys = jax.random.split(jax.random.PRNGKey(3), runs)
    data = jax.jit(jax.vmap(lambda k: S.simulate_run(k, st)[:3]))(keys)
    fns = {}
    for label, ad in methods("Q").items():
        def f(d, ad=ad):
            def one(prior, ys, us):
                if ad is None:
                    return jn.gaussian_filter(st.model, prior, ys, method=jn.Extended(), us=us, mask=st.step_mask,
                                              save_every=st.K).mean
                return jn.adaptive_filter(st.model, prior, ys, method=jn.Extended(), adaptive=ad, us=us,
                                          mask=st.step_mask, save_every=st.K).mean
            return jax.vmap(one)(*d)
        t = time.perf_counter()
        fns[label] = (jax.jit(f).lower(data).compile(), (data,))
        say(f"compile {label}: {time.perf_counter() - t:.1f} s")
    timed = timed_alternately(fns, calls, keep=lambda out: None)
    base = timed["plain"][0]
    out = {}
    for label, (sec, _) in timed.items():
        out[label] = {"s": sec, "ratio": sec / base, "us_per_step_run": 1e6 * sec / (runs * st.T)}
        say(f"INS step cost, {label:22s}: {sec:.3f} s per call ({out[label]['us_per_step_run']:.1f} µs/step/run), "
            f"{sec / base:.2f}x the plain EKF")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--calls", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="4 runs, a short INS course, no hedge sweep")
    a, folder = parse_with_out(ap, argv, __file__)
    runs = 4 if a.quick else a.runs
    say = Report()
    t0 = time.perf_counter()
    cv, ct = constant_velocity(), coordinated_turn()
    rows = target_rows(say, "constant velocity (EKF)", cv, runs, 400, jn.Extended())
    mask = np.repeat((np.arange(400) % 6 < 2)[:, None], 2, axis=1)
    rows += target_rows(say, "constant velocity, 1/5 s fixes", cv, runs, 400, jn.Extended(), mask=mask,
                        cases=[(0.01, 10.0, "both"), (100.0, 0.1, "both")])
    rows += target_rows(say, "coordinated turn (EKF)", ct, runs, 400, jn.Extended())
    rows += target_rows(say, "coordinated turn (UKF)", ct, runs, 400, jn.Unscented())
    kw = dict(turns=1, straight=5.0) if a.quick else dict(turns=3, straight=40.0)
    st = S.prepare(S.StudyConfig(scenario_kwargs=kw))
    say(f"INS: {st.T} IMU steps, {st.T // st.K} fixes, {runs} runs")
    ins, hedge = ins_rows(say, st, runs, hedges=() if a.quick else (0.0, 0.5, 1.0))
    costs = step_costs(say, st, runs, a.calls)
    say(f"wall {time.perf_counter() - t0:.0f} s")
    say.write(folder, "adaptive_methods", "Adaptation methods on models that are not random walks",
              data={"runs": runs, "quick": a.quick, "rows": rows + ins, "hedge": hedge, "costs": costs})


if __name__ == "__main__":
    main()
