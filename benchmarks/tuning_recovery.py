"""Recovery of the INS UKF's Q and α by gradient descent on the fixes' likelihood.

    python benchmarks/tuning_recovery.py [--runs 2] [--turns 4] [--steps 120]

Data simulated with the HG1700's VRW and ARW on a shortened meander (``--turns``) over
``--runs`` runs; the UKF starts with Q off by 100× (both densities ×10) and α = 1e-3, and Adam
minimizes the mean NLL. Prints the fitted densities against the truth, with standard errors
from the NLL's curvature (central second differences), and the pre-update position error of
fresh runs filtered with the start and the fitted parameters. Writes
``benchmarks/results/tuning_recovery/summary.json``.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)
import time  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from _common import parse_with_out, write_results  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
import optax  # noqa: E402

from _tuning import data_parser, GRADE, nll_fn, scores  # noqa: E402
from jaxnav.learn import alpha_from_raw, alpha_to_raw, tune  # noqa: E402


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
        "error_start": scores(setup, np.asarray(start), fresh),
        "error_fit": scores(setup, p, fresh),
        "error_true": scores(setup, np.asarray(jnp.concatenate([truth, jnp.atleast_1d(alpha_to_raw(0.5))])), fresh),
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


def main(argv=None):
    ap = data_parser(__doc__)
    ap.add_argument("--steps", type=int, default=120, help="Adam steps")
    args, out = parse_with_out(ap, argv, __file__)
    write_results(out, "summary", data=recovery(args.runs, args.turns, args.steps))


if __name__ == "__main__":
    main()
