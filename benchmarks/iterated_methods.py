"""Iterated Gaussian filters and smoothers where iterating matters (bearings-only tracking) and
where it does not (the INS at 10 s fixes).

    python benchmarks/iterated_methods.py [--runs 100] [--steps 50] [--quick]

A target moving at nearly constant velocity (state: position and velocity, 2-D) passes
between two bearing sensors 20 m apart, from a prior 5 m wide: the bearings bend sharply over
the prior's spread, which is where one linearization lands an update off the posterior. Every
member of jaxnav's Gaussian bank runs on the same simulated runs (vmapped): EKF, UKF, the
iterated EKF and posterior-linearization filters, the RTS smoothers, IEKS and IPLS (cubature
and Gauss-Hermite); beside them dynamax (if installed) on the same data, its EKF and EKS
checked equal to jaxnav's, and its EKF with ``num_iter`` > 1, which re-conditions the posterior
on the same measurement (measured here on a linear model: its covariance shrinks with every
iteration, which an iterated update must not do). Scores per method: position RMSE (all steps,
and after the first 5), the averaged NEES of the 4-state against its 95 % band, the paired RMSE
change against the EKS; compile and run times separately (medians of 3). Then the 21-state INS
on a meander with RTK fixes every 10 s: EKS, IEKS and URTS paired over runs. Writes
``benchmarks/results/iterated_methods/iterated_methods.{md,json}``.
"""

from __future__ import annotations

import argparse
import math
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import record_wall, results_dir, write_results  # noqa: E402

SENSORS = np.array([[0.0, 0.0], [20.0, 0.0]])
DT, Q_ACC, SIGMA_B = 1.0, 0.05, math.radians(1.0)
LOST = 5.0  # [m] a run's position RMSE beyond which the target counts as lost
F = np.array([[1, 0, DT, 0], [0, 1, 0, DT], [0, 0, 1, 0], [0, 0, 0, 1]], float)
Q = Q_ACC * np.array([[DT**3 / 3, 0, DT**2 / 2, 0], [0, DT**3 / 3, 0, DT**2 / 2], [DT**2 / 2, 0, DT, 0],
                      [0, DT**2 / 2, 0, DT]])
PRIOR = jn.Gaussian(jnp.array([-4.0, 12.0, 0.8, -0.3]), jnp.diag(jnp.array([5.0, 5.0, 0.5, 0.5]) ** 2))


def bearings(x):
    d = x[:2] - jnp.asarray(SENSORS)
    return jnp.arctan2(d[:, 1], d[:, 0])


MODEL = jn.GaussianSSM(f=lambda x: jnp.asarray(F) @ x, h=bearings, Q=Q, R=SIGMA_B**2 * np.eye(2))


def simulate(key, steps: int):
    """Truth (steps, 4) from a draw of the prior, and bearings (steps, 2)."""
    k0, kq, kr = jax.random.split(key, 3)
    x0 = PRIOR.mean + jnp.linalg.cholesky(PRIOR.cov) @ jax.random.normal(k0, (4,))
    w = jax.random.normal(kq, (steps, 4)) @ jnp.linalg.cholesky(jnp.asarray(Q)).T

    def step(x, wk):
        x = jnp.asarray(F) @ x + wk
        return x, x

    xs = jax.lax.scan(step, x0, w)[1]
    ys = jax.vmap(bearings)(xs) + SIGMA_B * jax.random.normal(kr, (steps, 2))
    return xs, ys


def methods(iterations: int) -> dict:
    """name -> a function ys (T, 2) -> (mean (T, 4), cov (T, 4, 4)), all jaxnav."""
    cub, gh = jn.Unscented(jn.CubatureSigmaPoints()), jn.Unscented(jn.GaussHermiteSigmaPoints(3))

    def filt(method):
        return lambda ys: (lambda r: (r.mean, r.cov))(jn.gaussian_filter(MODEL, PRIOR, ys, method=method))

    def smooth(method, smoother):
        def run(ys):
            r = jn.gaussian_filter(MODEL, PRIOR, ys, method=method)
            s = jn.gaussian_smoother(MODEL, PRIOR, r, method=smoother)
            return s.mean, s.cov
        return run

    def iterated(method):
        return lambda ys: (lambda r: (r.mean, r.cov))(jn.iterated_smoother(MODEL, PRIOR, ys, method=method,
                                                                          iterations=iterations))

    return {"EKF": filt(jn.Extended()), "UKF (cubature)": filt(cub),
            f"IEKF ({iterations})": filt(jn.Iterated(jn.Extended(), iterations=iterations)),
            f"IPLF cubature ({iterations})": filt(jn.Iterated(cub, iterations=iterations)),
            "EKS": smooth(jn.Extended(), jn.Extended()), "URTS (cubature)": smooth(cub, cub),
            f"IEKS ({iterations})": iterated(jn.Extended()), f"IPLS cubature ({iterations})": iterated(cub),
            f"IPLS Gauss-Hermite 3 ({iterations})": iterated(gh)}


def dynamax_methods() -> dict:
    """dynamax's EKF (num_iter 1 and 5) and EKS on the same model, started from jaxnav's
    prediction of x_1 (dynamax conditions its initial belief on the first measurement)."""
    try:
        from dynamax.nonlinear_gaussian_ssm import ParamsNLGSSM, extended_kalman_filter, extended_kalman_smoother
    except ImportError:
        return {}
    Fj = jnp.asarray(F)
    params = ParamsNLGSSM(Fj @ PRIOR.mean, Fj @ PRIOR.cov @ Fj.T + jnp.asarray(Q), lambda x: Fj @ x, jnp.asarray(Q),
                          bearings, SIGMA_B**2 * jnp.eye(2))

    def filt(k):
        return lambda ys: (lambda r: (r.filtered_means, r.filtered_covariances))(
            extended_kalman_filter(params, ys, num_iter=k))

    def eks(ys):
        r = extended_kalman_smoother(params, ys)
        return r.smoothed_means, r.smoothed_covariances

    return {"dynamax EKF": filt(1), "dynamax EKF num_iter=5": filt(5), "dynamax EKS": eks}


def dynamax_on_a_linear_model() -> dict | None:
    """dynamax's EKF with num_iter 1, 2, 5 on a linear model: the last filtered position
    variance (which an iterated update leaves unchanged), and num_iter=1's largest difference
    from jaxnav's Kalman filter over the run."""
    try:
        from dynamax.nonlinear_gaussian_ssm import ParamsNLGSSM, extended_kalman_filter
    except ImportError:
        return None
    Fj, Hm = jnp.asarray(F), jnp.array([[1.0, 0.0, 0.0, 0.0]])
    params = ParamsNLGSSM(Fj @ PRIOR.mean, Fj @ PRIOR.cov @ Fj.T + jnp.asarray(Q), lambda x: Fj @ x, jnp.asarray(Q),
                          lambda x: Hm @ x, 0.3 * jnp.eye(1))
    ys = jnp.asarray(np.random.default_rng(0).normal(size=(20, 1)))
    runs = {k: extended_kalman_filter(params, ys, num_iter=k) for k in (1, 2, 5)}
    kf = jn.ekf(jn.GaussianSSM(f=lambda x: Fj @ x, h=lambda x: Hm @ x, Q=Q, R=0.3 * np.eye(1)), PRIOR, ys)
    return {"variance": {k: float(r.filtered_covariances[-1][0, 0]) for k, r in runs.items()},
            "max_diff_num_iter_1": float(np.abs(np.asarray(runs[1].filtered_means) - np.asarray(kf.mean)).max())}


def ins_section(runs: int, iterations: int, short: bool) -> tuple[list[str], dict]:
    """The 21-state INS on the simulated meander (the study's, 885 s, 18 turns; ``short``: 70 s,
    two turns) with RTK fixes every 10 s: the EKS, the IEKS and the URTS, paired over runs:
    position RMSE against the truth, and how far the IEKS moved the EKS's trajectory."""
    from jaxnav.experiments import ins_study as S

    kwargs = (("turns", 2), ("straight", 10.0)) if short else ()
    st = S.prepare(S.StudyConfig(scenario_kwargs=kwargs, interval=10.0))
    pos = jax.vmap(st.model.antenna_position)
    truth = pos(jax.vmap(lambda k: S.truth_state(st, k))(jnp.arange(1, st.T + 1)))
    mask = jnp.zeros(st.T, bool).at[st.fix_index - 1].set(True)
    cub = jn.Unscented(jn.CubatureSigmaPoints())
    rows = {"EKS": [], f"IEKS ({iterations})": [], "URTS (cubature)": [], "IEKS − EKS, max [m]": [], "passes": []}
    for r in range(runs):
        prior, ys, us, _ = S.simulate_run(jax.random.PRNGKey(1000 + r), st)
        eks = jn.iterated_smoother(st.model, prior, ys, us=us, mask=mask, iterations=1)
        ieks = jn.iterated_smoother(st.model, prior, ys, us=us, mask=mask, iterations=iterations)
        f = jn.gaussian_filter(st.model, prior, ys, method=cub, us=us, mask=mask)
        urts = jn.gaussian_smoother(st.model, prior, f, method=cub, us=us)
        for name, res in (("EKS", eks), (f"IEKS ({iterations})", ieks), ("URTS (cubature)", urts)):
            rows[name].append(float(np.sqrt(np.mean(np.sum(np.asarray(pos(res.mean) - truth) ** 2, axis=1)))))
        rows["IEKS − EKS, max [m]"].append(float(np.abs(np.asarray(pos(ieks.mean) - pos(eks.mean))).max()))
        rows["passes"].append(int(ieks.iterations))
    base = np.array(rows["EKS"])
    length = f"{st.T * float(st.imu.dt[0]):.0f} s"
    lines = ["", f"## The INS at 10 s fixes ({runs} paired runs, the meander over {length}, HG1700)", "",
             "| smoother | position RMSE [cm] | vs EKS [%] |", "|---|---:|---:|"]
    for name in ("EKS", f"IEKS ({iterations})", "URTS (cubature)"):
        d = 100 * (np.array(rows[name]) - base) / base
        lines.append(f"| {name} | {100 * np.mean(rows[name]):.2f} | {d.mean():+.3f} ± {d.std(ddof=1) / math.sqrt(runs):.3f} |")
    lines += ["", f"The IEKS ran {min(rows['passes'])}-{max(rows['passes'])} passes and moved the EKS's antenna track by at "
              f"most {1000 * max(rows['IEKS − EKS, max [m]']):.3f} mm."]
    return lines, rows


def timed(fn, ys) -> tuple[float, float, tuple]:
    """(compile + first run [s], median of 3 runs [s], output) of jit(vmap(fn)) on ys (R, T, 2)."""
    f = jax.jit(jax.vmap(fn))
    t = time.perf_counter()
    out = jax.block_until_ready(f(ys))
    first = time.perf_counter() - t
    runs = []
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(f(ys))
        runs.append(time.perf_counter() - t)
    return first, float(np.median(runs)), out


def scores(xs, mean, cov) -> dict:
    err = np.asarray(mean) - np.asarray(xs)  # (R, T, 4)
    pos = np.sqrt((err[..., :2] ** 2).sum(-1))  # (R, T)
    nees = np.einsum("rti,rtij,rtj->rt", err, np.linalg.inv(np.asarray(cov)), err)
    return {"rmse_run": np.sqrt((pos**2).mean(1)), "rmse_late_run": np.sqrt((pos[:, 5:] ** 2).mean(1)),
            "nees": float(nees.mean()), "nees_steps": nees.mean(0)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ins-runs", type=int, default=6)
    ap.add_argument("--quick", action="store_true", help="10 runs of 20 steps; the INS on 70 s, 3 runs")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.quick:
        args.runs, args.steps = 10, 20
    t0 = time.perf_counter()
    out = results_dir(__file__, args.out)
    xs, ys = jax.vmap(lambda k: simulate(k, args.steps))(jax.random.split(jax.random.PRNGKey(args.seed), args.runs))
    res, outputs = {}, {}
    for name, fn in {**methods(args.iterations), **dynamax_methods()}.items():
        compile_s, run_s, (m, P) = timed(fn, ys)
        outputs[name] = np.asarray(m)
        res[name] = {**scores(xs, m, P), "compile_s": compile_s, "run_s": run_s}
        print(f"{name}: {time.perf_counter() - t0:.0f} s", flush=True)
    n = args.runs * args.steps * 4  # averaged NEES ~ χ²_n / (runs·steps)
    band = (stats.chi2.ppf(0.025, n) / (args.runs * args.steps), stats.chi2.ppf(0.975, n) / (args.runs * args.steps))
    base = res["EKS"]["rmse_run"]
    lines = ["# Iterated Gaussian filters and smoothers: bearings-only tracking", "",
             f"Written by `benchmarks/iterated_methods.py`: {args.runs} runs of {args.steps} steps, two bearing sensors "
             f"20 m apart, σ {math.degrees(SIGMA_B):g}°, a prior 5 m wide; {args.iterations} iterations at most. Paired "
             "change: the run's position RMSE against the EKS's, mean ± s.e. over runs (negative: better). NEES of the "
             f"4-state averaged over runs and steps; its 95 % band for a consistent estimator is {band[0]:.2f}-{band[1]:.2f}.",
             f"Lost: runs whose position RMSE exceeds {LOST:g} m (the filter or smoother lost the target); they "
             "dominate the pooled RMSE, so the median is beside it.",
             "", "| method | position RMSE [m] | median [m] | lost | after step 5 [m] | vs EKS [%] | NEES | compile [s] | "
             "run [s] |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, r in res.items():
        d = 100 * (r["rmse_run"] - base) / base
        lines.append(f"| {name} | {np.sqrt((r['rmse_run'] ** 2).mean()):.3f} | {np.median(r['rmse_run']):.3f} | "
                     f"{int((r['rmse_run'] > LOST).sum())} | {np.sqrt((r['rmse_late_run'] ** 2).mean()):.3f} | "
                     f"{d.mean():+.1f} ± {d.std(ddof=1) / math.sqrt(d.size):.1f} | {r['nees']:.2f} | {r['compile_s']:.2f} | "
                     f"{r['run_s']:.3f} |")
    lin = dynamax_on_a_linear_model()
    checks = {}
    if "dynamax EKF" in outputs:
        # on the runs where the EKF holds: where it loses the target, rounding differences (its
        # Joseph-form update against dynamax's P − KSKᵀ) grow with the divergence
        held = res["EKF"]["rmse_run"] < 2.0
        checks = {f"dynamax {m} against jaxnav's, max |Δ mean| [m]": float(np.abs(outputs[f"dynamax {m}"][held]
                                                                                 - outputs[m][held]).max())
                  for m in ("EKF", "EKS")}
        lines += ["", f"Same algorithm, same data, on the {int(held.sum())} runs where the EKF holds (RMSE < 2 m): "
                  + "; ".join(f"{k} {v:.1e}" for k, v in checks.items()) + "."]
        lines += ["", "dynamax's `extended_kalman_filter(num_iter=k)` re-linearizes about the posterior and conditions it on "
                  "the same measurement again: on a linear model (position observed, σ² 0.3) its last filtered position "
                  "variance is " + ", ".join(f"{v:.4f} at num_iter={k}" for k, v in lin["variance"].items()) + "; the "
                  "Kalman filter's is the first (num_iter=1 is jaxnav's Kalman filter to "
                  f"{lin['max_diff_num_iter_1']:.0e} there), and jaxnav's `Iterated` keeps it at any iteration count "
                  "(tested)."]
    else:
        lines += ["", "dynamax is not installed: `pip install dynamax` (the `bench` extra) adds it beside jaxnav."]
    ins_lines, ins = ins_section(3 if args.quick else args.ins_runs, 6, args.quick)
    lines += ins_lines
    text = "\n".join(lines) + "\n"
    data = {"config": vars(args) | {"out": None}, "band": band, "linear_dynamax": lin, "checks": checks, "ins": ins,
            "methods": {k: {kk: (vv.tolist() if isinstance(vv, np.ndarray) else vv) for kk, vv in v.items()}
                        for k, v in res.items()}}
    write_results(out, "iterated_methods", text, data)
    print(text)
    record_wall(out, __file__, time.perf_counter() - t0, args.quick)


if __name__ == "__main__":
    main()
