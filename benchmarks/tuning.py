"""Gradient tuning of the INS UKF (issue 6): gradient cost, recovery of Q and α, an α × Q map.

    python benchmarks/tuning.py [--runs 2] [--turns 4] [--steps 120] [--grid-seeds 4] [--profile-sets 4] [--parts cost,recovery,profile,map]

1. Cost: the negative log-likelihood of the fixes of one run of the full 885 s meander (50 Hz
   IMU, 1 Hz RTK) and its gradient in (log VRW, log ARW, α), each in a fresh process: compile
   and run seconds (median of 3) and peak resident memory, and their ratio. Then the least
   ratio any checkpointing scheme could reach (``step_floor``: one step's reverse timed with
   every residual at hand), and the same ratio for the peers on one model all can run
   (Lorenz-96 of ``perf_gaussian.py``, 21 states, 5000 steps): the UKF of jaxnav and dynamax,
   the EKF of jaxnav, dynamax and cuthbert, in the same process on the same data. A peer's
   ratio means little alone (a slow forward pass makes a small ratio), so its seconds are
   printed too.
2. Recovery: data simulated with the HG1700's VRW and ARW on a shortened meander (``--turns``)
   over ``--runs`` runs; the UKF starts with Q off by 100× (both densities ×10) and α = 1e-3,
   and Adam minimizes the mean NLL. Prints the fitted densities against the truth, with
   standard errors from the NLL's curvature (central second differences), and the pre-update
   position error of fresh runs filtered with the start and the fitted parameters.
3. Profile: how far the VRW's maximum-likelihood Q strays between independent data sets of
   the same size (EKF, true ARW), against the 1σ the NLL's curvature gives and the sandwich's
   (:func:`jaxnav.learn.standard_errors`, from the runs' scores).
4. Map: a sweep of α × Q scale on the full meander (:mod:`jaxnav.experiments.ins_sweep`, what
   ``jaxnav sweep`` runs; ``--grid-seeds`` runs per point, the same runs at every point), drawn
   as a heat map of the curved-segment error std.

Results go to ``benchmarks/results/tuning/`` (summary.json, sweep/, heatmap.png).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import resource
import statistics
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

import jaxnav as jn  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.core.linearization import Unscented  # noqa: E402
from jaxnav.experiments import ins_sweep  # noqa: E402
from jaxnav.filters.gaussian import filter_step  # noqa: E402
from jaxnav.learn import alpha_from_raw, alpha_to_raw, standard_errors, tune  # noqa: E402
from jaxnav.nav.imu import GRADES  # noqa: E402
from jaxnav.nav.ins_model import InsModel  # noqa: E402

OUT = Path(__file__).parent / "results" / "tuning"
GRADE = GRADES["HG1700"]


def ukf(setup, prior, ys, us, vrw, arw, alpha):
    """The INS UKF of one run with the given densities and α, stored at the fixes."""
    model = InsModel(setup.model.origin, vrw, arw)
    return jn.ukf(model, prior, ys, us=us, mask=setup.step_mask, save_every=setup.K,
                  sigma_points=jn.ScaledSigmaPoints(alpha=alpha))


def nll_fn(setup):
    """NLL of one run's fixes as a function of raw parameters (log VRW, log ARW, α raw)."""
    def nll(p, prior, ys, us):
        return -ukf(setup, prior, ys, us=us, mask=jnp.exp(p[0]), sigma_points=jnp.exp(p[1]), save_every=alpha_from_raw(p[2])).log_likelihood
    return nll


def _median_s(compiled, args, repeats: int):
    """Median wall seconds of ``repeats`` calls of a compiled function, and its last value."""
    runs = []
    for _ in range(repeats):
        t = time.perf_counter()
        val = jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t)
    return statistics.median(runs), val


def _cost(kind: str) -> dict:
    jax.config.update("jax_enable_x64", True)
    cfg = S.StudyConfig()
    setup = S.prepare(cfg)
    data = jax.jit(lambda k: S.simulate_run(k, setup))(jax.random.PRNGKey(0))[:3]
    nll = nll_fn(setup)
    f = jax.jit(nll if kind == "forward" else jax.value_and_grad(nll))
    p = jnp.array([np.log(GRADE.vrw), np.log(GRADE.arw), float(alpha_to_raw(0.5))])
    t = time.perf_counter()
    c = f.lower(p, *data).compile()
    compile_s = time.perf_counter() - t
    return {"compile_s": compile_s, "run_s": _median_s(c, (p, *data), 3)[0], "steps": setup.T,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def cost() -> dict:
    out = {}
    for kind in ("forward", "gradient"):  # a fresh process each, so each peak memory is its own
        with multiprocessing.get_context("spawn").Pool(1) as pool:
            out[kind] = pool.apply(_cost, (kind,))
    out["ratio"] = out["gradient"]["run_s"] / out["forward"]["run_s"]
    f, g = out["forward"], out["gradient"]
    print(f"cost over the full meander ({f['steps']} IMU steps): forward compile {f['compile_s']:.1f} s, "
          f"run {f['run_s']:.2f} s, peak {f['peak_rss_mb']:.0f} MB; gradient compile {g['compile_s']:.1f} s, "
          f"run {g['run_s']:.2f} s, peak {g['peak_rss_mb']:.0f} MB; gradient / forward = {out['ratio']:.1f}x",
          flush=True)
    return out


def _timed(f, p0, repeats: int = 5) -> dict:
    """Compile and median run seconds of f and of its value and gradient at p0."""
    row = {}
    for kind, g in (("forward", f), ("gradient", jax.value_and_grad(f))):
        t = time.perf_counter()
        c = jax.jit(g).lower(p0).compile()
        row[kind + "_compile_s"] = time.perf_counter() - t
        row[kind + "_s"], val = _median_s(c, (p0,), repeats)
    row["nll"] = float(val[0])
    row["ratio"] = row["gradient_s"] / row["forward_s"]
    return row


def step_floor(repeats: int = 200) -> dict:
    """The least gradient / forward ratio any checkpointing scheme can reach for the INS UKF as
    XLA compiles JAX's derivative: every scheme runs each step forward at least once and its
    reverse once, so the ratio is at least 1 + (reverse / forward) of one step. The reverse is
    timed with every residual already at hand (the step's VJP closure, applied ``repeats``
    times in a scan to a cotangent carried from call to call), i.e. with no recomputation and
    no residual stored or read per step; the forward is the same step scanned as many times.
    Measured for a step without a fix (49 of 50) and one with a fix, then weighted; the
    forward and reverse calls alternate, medians of 25 each."""
    cfg = S.StudyConfig(scenario_kwargs={"turns": 1})
    setup = S.prepare(cfg)
    prior, _, us = jax.jit(lambda k: S.simulate_run(k, setup))(jax.random.PRNGKey(0))[:3]
    u = jax.tree_util.tree_map(lambda a: a[setup.K // 2], us)
    method = Unscented(jn.ScaledSigmaPoints(alpha=0.5))
    p = jnp.log(jnp.array([GRADE.vrw, GRADE.arw]))
    n = prior.cov.shape[0]

    def timed_pair(f, f_args, r, r_args, calls: int = 25):
        # Alternate the two calls so that a slow spell of the machine hits both alike.
        cf, cr = jax.jit(f).lower(*f_args).compile(), jax.jit(r).lower(*r_args).compile()
        tf, tr = [], []
        for _ in range(calls):
            for c, a, ts in ((cf, f_args, tf), (cr, r_args, tr)):
                t = time.perf_counter()
                jax.block_until_ready(c(*a))
                ts.append(time.perf_counter() - t)
        return statistics.median(tf) / repeats, statistics.median(tr) / repeats

    out = {}
    for fix in (False, True):
        observed = jnp.full((3,), fix)

        def step(p, m, P, observed=observed):
            model = InsModel(setup.model.origin, jnp.exp(p[0]), jnp.exp(p[1]))
            (m, P), outs = filter_step(model, method, (m, P), (u, jnp.zeros(3), observed))
            return m, P, outs[-1]

        def forward(p, m, P, step=step):
            def body(carry, _):
                m, P, ll = carry
                m, P, dll = step(p, m, P)
                return (m, P, ll + dll), None
            return jax.lax.scan(body, (m, P, 0.0), None, length=repeats)[0]

        def reverse(vjp):
            def body(ct, _):
                _, gm, gP = vjp((*ct, jnp.ones(())))
                scale = 1.0 / (1.0 + jnp.sum(jnp.abs(gm)) + jnp.sum(jnp.abs(gP)))  # keep it finite
                return (gm * scale, gP * scale), None
            return jax.lax.scan(body, (jnp.ones_like(prior.mean), jnp.ones((n, n))), None, length=repeats)[0]

        vjp = jax.vjp(step, p, prior.mean, prior.cov)[1]
        f, r = timed_pair(forward, (p, prior.mean, prior.cov), reverse, (vjp,))
        out["fix" if fix else "no_fix"] = {"forward_us": 1e6 * f, "reverse_us": 1e6 * r, "reverse_over_forward": r / f}
    a, b, K = out["no_fix"], out["fix"], setup.K
    reverse, forward = (K - 1) * a["reverse_us"] + b["reverse_us"], (K - 1) * a["forward_us"] + b["forward_us"]
    out["floor_ratio"] = 1 + reverse / forward
    print(f"one INS UKF step: forward {a['forward_us']:.1f} us, reverse with every residual at hand "
          f"{a['reverse_us']:.1f} us ({a['reverse_over_forward']:.2f}x); with a fix {b['forward_us']:.1f} / "
          f"{b['reverse_us']:.1f} us ({b['reverse_over_forward']:.2f}x): no scheme gets below "
          f"{out['floor_ratio']:.1f}x", flush=True)
    return out


def peer_cost(steps: int = 5000) -> dict:
    """Gradient / forward of the NLL in (log Q scale, log R scale) on Lorenz-96 (21 states),
    on the same data in the same process: the UKF of jaxnav and dynamax, and the EKF of
    jaxnav, dynamax and cuthbert (which has no sigma-point filter). Peers not installed are
    skipped. dynamax starts from jaxnav's predicted belief about x_1 (held fixed), so all
    evaluate the same likelihood; cuthbert, like jaxnav, starts from the prior about x_0."""
    sys.path.insert(0, str(Path(__file__).parent))
    from perf_gaussian import FORCING, N, Q, R, l96, observe, simulate

    ys = jnp.asarray(simulate(1, steps)[0])
    prior = jn.Gaussian(jnp.full(N, FORCING), 4.0 * jnp.eye(N))
    rule = jn.ScaledSigmaPoints(1.0, 2.0, 0.0)
    p0 = jnp.zeros(2)

    def model(p):
        return jn.GaussianSSM(f=l96, h=observe, Q=jnp.exp(p[0]) * Q, R=jnp.exp(p[1]) * R)

    fns = {
        "ukf": {"jaxnav": lambda p, ys=ys: -jn.ukf(model(p), prior, ys, sigma_points=rule).log_likelihood},
        "ekf": {"jaxnav": lambda p, ys=ys: -jn.ekf(model(p), prior, ys).log_likelihood},
    }
    try:
        from dynamax.nonlinear_gaussian_ssm import (ParamsNLGSSM, UKFHyperParams, extended_kalman_filter,
                                                    unscented_kalman_filter)

        def dynamax(first, run):
            m1, P1 = first.pred_mean[0], first.pred_cov[0]

            def nll(p, ys=ys):
                params = ParamsNLGSSM(m1, P1, l96, jnp.exp(p[0]) * jnp.asarray(Q), observe,
                                      jnp.exp(p[1]) * jnp.asarray(R))
                return -run(params, ys).marginal_loglik
            return nll

        hyper = UKFHyperParams(alpha=1.0, beta=2.0, kappa=0.0)
        fns["ukf"]["dynamax"] = dynamax(jn.ukf(model(p0), prior, ys[:1], sigma_points=rule),
                                        lambda params, ys: unscented_kalman_filter(params, ys, hyper, output_fields=[]))
        fns["ekf"]["dynamax"] = dynamax(jn.ekf(model(p0), prior, ys[:1]),
                                        lambda params, ys: extended_kalman_filter(params, ys, output_fields=[]))
    except ImportError as e:
        print(f"dynamax not installed ({e}); its rows are skipped")
    try:
        import cuthbert
        from cuthbert.gaussian import moments

        def cuthbert_nll(p, ys=ys):
            chol_Q = jnp.exp(0.5 * p[0]) * jnp.linalg.cholesky(jnp.asarray(Q))
            chol_R = jnp.exp(0.5 * p[1]) * jnp.linalg.cholesky(jnp.asarray(R))
            filt = moments.build_filter(
                prior.mean, jnp.linalg.cholesky(prior.cov),
                lambda state, y: ((lambda x: (l96(x), chol_Q)), state.mean),
                lambda state, y: ((lambda x: (observe(x), chol_R)), state.mean, y))
            return -cuthbert.filter(filt, ys, filt.init_prepare()).log_normalizing_constant[-1]

        fns["ekf"]["cuthbert"] = cuthbert_nll
    except ImportError as e:
        print(f"cuthbert not installed ({e}); its row is skipped")
    out = {}
    for kind, peers in fns.items():
        out[kind] = {}
        for name, f in peers.items():
            row = out[kind][name] = _timed(f, p0)
            print(f"Lorenz-96 {kind.upper()} NLL ({steps} steps), {name}: NLL {row['nll']:.4f}, "
                  f"forward {row['forward_s'] * 1e3:.0f} ms, gradient {row['gradient_s'] * 1e3:.0f} ms, "
                  f"gradient / forward = {row['ratio']:.1f}x", flush=True)
        # Lorenz-96 is chaotic: rounding-level differences (dynamax adds 1e-9 to S's diagonal)
        # grow over thousands of steps, so the likelihoods are compared over the first 50.
        first = {name: float(f(p0, ys[:50])) for name, f in peers.items()}
        out[kind]["nll_50_steps"] = first
        print("  same likelihood, NLL over the first 50 steps: "
              + ", ".join(f"{v:.9f} ({k})" for k, v in first.items()))
        ours = out[kind]["jaxnav"]["gradient_s"]
        for name in peers:
            if name != "jaxnav":
                print(f"  jaxnav's gradient takes {ours / out[kind][name]['gradient_s']:.2f}x {name}'s time")
    return out


def scores(setup, cfg, p, keys) -> dict:
    """Pre-update 3-D error std [cm] on curved and straight fixes, mean over the runs of keys."""
    def one(key):
        prior, ys, us, _ = S.simulate_run(key, setup)
        return S.pre_update_errors(setup, ukf(setup, prior, ys, us=us, mask=jnp.exp(p[0]), sigma_points=jnp.exp(p[1]),
                                              save_every=alpha_from_raw(p[2])))

    err = np.asarray(jax.jit(jax.vmap(one))(keys))
    curved = np.asarray(setup.curved)
    return {"curved_std_cm": float(100 * err[:, curved].std(axis=1, ddof=1).mean()),
            "straight_std_cm": float(100 * err[:, ~curved].std(axis=1, ddof=1).mean())}


def recovery(runs: int, turns: int, steps: int) -> dict:
    cfg = S.StudyConfig(scenario_kwargs={"turns": turns})
    setup = S.prepare(cfg)
    data = jax.jit(jax.vmap(lambda k: S.simulate_run(k, setup)))(jax.random.split(jax.random.PRNGKey(1), runs))[:3]
    nll = nll_fn(setup)

    def loss(p):  # mean NLL per fix component, so the step size does not depend on the data size
        return jnp.mean(jax.vmap(nll, (None, 0, 0, 0))(p, *data)) / (3 * setup.fix_index.shape[0])

    truth = jnp.array([np.log(GRADE.vrw), np.log(GRADE.arw)])
    start = jnp.concatenate([truth + np.log(10.0), jnp.atleast_1d(alpha_to_raw(1e-3))])
    t = time.perf_counter()
    fit = tune(loss, start, optax.adam(0.1), steps=steps)
    tune_s = time.perf_counter() - t
    p = np.asarray(fit.params)
    # Uncertainty of the log densities: the full Hessian of the total NLL at the fit (central
    # differences), whose inverse gives the marginal standard errors and their correlation; the
    # truth's squared Mahalanobis distance from the fit is ~χ²₂ if the fit is only noisy.
    total = jax.jit(lambda q: loss(q) * 3 * setup.fix_index.shape[0] * runs)
    h, H = 0.05, np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(3)[i] * h, np.eye(3)[j] * h
            H[i, j] = (float(total(p + ei + ej)) - float(total(p + ei - ej)) - float(total(p - ei + ej))
                       + float(total(p - ei - ej))) / (4 * h * h)
    cov = np.linalg.inv(H)
    se = np.sqrt(np.diag(cov)).tolist()
    d = p[:2] - np.asarray(truth)
    fresh = jax.random.split(jax.random.PRNGKey(2), 4)
    res = {
        "runs": runs, "turns": turns, "steps": steps, "imu_steps_per_run": setup.T, "tune_s": tune_s,
        "loss_start": float(fit.loss[0]), "loss_end": float(fit.best_loss),
        "vrw": {"true": GRADE.vrw, "start": float(np.exp(start[0])), "fit": float(np.exp(p[0])), "se_log": se[0]},
        "arw": {"true": GRADE.arw, "start": float(np.exp(start[1])), "fit": float(np.exp(p[1])), "se_log": se[1]},
        "alpha": {"start": 1e-3, "fit": float(alpha_from_raw(p[2]))},
        "log_sigma_corr": float(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])),
        "truth_mahalanobis2": float(d @ H @ d),  # χ²₂: 95 % below 5.99
        "error_start": scores(setup, cfg, np.asarray(start), fresh),
        "error_fit": scores(setup, cfg, p, fresh),
        "error_true": scores(setup, cfg, np.asarray(jnp.concatenate([truth, jnp.atleast_1d(alpha_to_raw(0.5))])), fresh),
    }
    for k in ("vrw", "arw"):
        r = res[k]
        r["variance_ratio"] = (r["fit"] / r["true"]) ** 2
        print(f"{k}: true {r['true']:.3e}, start {r['start']:.3e}, fit {r['fit']:.3e} (Q ratio fit/true "
              f"{r['variance_ratio']:.3f}, 1σ {2 * r['se_log']:.3f} in log Q, marginal)")
    print(f"truth's squared Mahalanobis distance from the fit {res['truth_mahalanobis2']:.2f} (χ²₂ 95 %: 5.99), "
          f"correlation of the log densities {res['log_sigma_corr']:.2f}")
    print(f"alpha: start 1e-3, fit {res['alpha']['fit']:.3g}; loss {res['loss_start']:.4f} -> {res['loss_end']:.4f} "
          f"in {steps} steps, {tune_s:.0f} s", flush=True)
    for k in ("start", "fit", "true"):
        e = res[f"error_{k}"]
        print(f"pre-update error std with {k:5s} parameters: curved {e['curved_std_cm']:.3f} cm, "
              f"straight {e['straight_std_cm']:.3f} cm (4 fresh runs)")
    return res


def profile(runs: int, turns: int, seeds: int) -> dict:
    """How far the VRW's maximum-likelihood Q strays between data sets: for each of ``seeds``
    independent data sets (seed 1 is the recovery's), the EKF NLL at the true ARW over Q
    scales, its argmin from a quadratic fit in log Q, and the 1σ the curvature claims."""
    cfg = S.StudyConfig(scenario_kwargs={"turns": turns})
    setup = S.prepare(cfg)
    scales = np.array([0.7, 0.85, 1.0, 1.15, 1.3, 1.45, 1.6])

    def one_run(lq, d):  # one run's EKF NLL in log(Q / true Q) of the VRW
        model = InsModel(setup.model.origin, GRADE.vrw * jnp.exp(0.5 * lq), GRADE.arw)
        return -jn.ekf(model, d[0], d[1], us=d[2], mask=setup.step_mask, save_every=setup.K).log_likelihood

    rows = []
    for seed in range(1, seeds + 1):
        keys = jax.random.split(jax.random.PRNGKey(seed), runs)
        data = jax.jit(jax.vmap(lambda k: S.simulate_run(k, setup)))(keys)[:3]

        f = jax.jit(lambda lq, data=data: jnp.sum(jax.vmap(one_run, (None, 0))(lq, data)))
        vals = np.array([float(f(lq)) for lq in np.log(scales)])
        c = np.polyfit(np.log(scales), vals, 2)
        log_q = -c[1] / (2 * c[0])
        se = standard_errors(one_run, jnp.asarray(log_q), data, hessian=np.array([[2 * c[0]]]))
        rows.append({"seed": seed, "q_ratio": float(np.exp(log_q)), "curvature_se_log_q": float(se.se_hessian[0]),
                     "sandwich_se_log_q": float(se.se_sandwich[0])})
        print(f"  data set {seed} ({runs} runs): VRW Q ratio at the NLL's minimum {rows[-1]['q_ratio']:.3f} "
              f"(1σ in log Q: curvature {rows[-1]['curvature_se_log_q']:.3f}, sandwich "
              f"{rows[-1]['sandwich_se_log_q']:.3f})", flush=True)
    logs = np.log([r["q_ratio"] for r in rows])
    out = {"runs": runs, "sets": rows, "mean_log_ratio": float(logs.mean()), "spread_log_ratio": float(logs.std(ddof=1)),
           **{f"rms_{kind}_se": float(np.sqrt(np.mean([r[f"{kind}_se_log_q"] ** 2 for r in rows])))
              for kind in ("curvature", "sandwich")}}
    print(f"VRW profile over {seeds} data sets: mean log Q ratio {out['mean_log_ratio']:+.3f}, spread {out['spread_log_ratio']:.3f} "
          f"against the curvature's {out['rms_curvature_se']:.3f} and the sandwich's {out['rms_sandwich_se']:.3f} (RMS)", flush=True)
    return out


def heat_map(seeds: int, out: Path) -> dict:
    grid = {"alpha": [1e-3, 1e-2, 0.1, 0.5, 1.0], "q_scale": [0.01, 0.1, 1.0, 10.0, 100.0]}
    t = time.perf_counter()
    res = ins_sweep.run(grid, seeds, out / "sweep", chunk=seeds)  # the UKF with Q × q_scale
    wall = time.perf_counter() - t
    table = 100 * res["curved_std"].mean(axis=1).reshape(len(grid["alpha"]), len(grid["q_scale"]))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    im = ax.imshow(table, origin="lower", cmap="viridis")
    ax.set_xticks(range(len(grid["q_scale"])), [f"{q:g}" for q in grid["q_scale"]])
    ax.set_yticks(range(len(grid["alpha"])), [f"{a:g}" for a in grid["alpha"]])
    for (i, j), v in np.ndenumerate(table):
        ax.text(j, i, f"{v:.2f}", ha="center", va="center", color="w", fontsize=8)
    ax.set(xlabel="Q scale (filter / truth)", ylabel="UKF α",
           title=f"curved-segment pre-update error std [cm], meander, {seeds} runs")
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(out / "heatmap.png", dpi=120)
    plt.close(fig)
    print(f"α × Q-scale sweep ({wall:.0f} s; chunks already in {out / 'sweep'} are reused), curved std [cm], rows α {grid['alpha']}, columns Q scale {grid['q_scale']}:")
    for a, row in zip(grid["alpha"], table):
        print(f"  α={a:<6g} " + " ".join(f"{v:6.3f}" for v in row))
    return {"grid": grid, "curved_std_cm": table.tolist(), "wall_s": wall}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=2, help="simulated runs the tuning fits")
    ap.add_argument("--turns", type=int, default=4, help="meander turns of the tuning data (18: the full survey)")
    ap.add_argument("--steps", type=int, default=120, help="Adam steps")
    ap.add_argument("--grid-seeds", type=int, default=4, help="runs per point of the α × Q map")
    ap.add_argument("--profile-sets", type=int, default=4, help="data sets of --runs runs for the VRW profile")
    ap.add_argument("--parts", default="cost,recovery,profile,map",
                    help="comma-separated parts to run; the others keep their entries of an earlier summary.json")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    if args.profile_sets < 2:
        ap.error("--profile-sets must be at least 2 (the spread between data sets needs two)")
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"jax {jax.__version__}, {jax.devices()[0].platform}, python {sys.version.split()[0]}", flush=True)
    parts = set(args.parts.split(","))
    old = args.out / "summary.json"
    summary = json.loads(old.read_text()) if old.exists() else {}
    if "cost" in parts:
        summary["cost"] = cost()
        summary["step_floor"] = step_floor()
        summary["peer_cost"] = peer_cost()
    if "recovery" in parts:
        summary["recovery"] = recovery(args.runs, args.turns, args.steps)
    if "profile" in parts:
        summary["vrw_profile"] = profile(args.runs, args.turns, args.profile_sets)
    if "map" in parts:
        summary["heat_map"] = heat_map(args.grid_seeds, args.out)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
