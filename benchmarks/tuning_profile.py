"""How far the VRW's maximum-likelihood Q strays between independent data sets of the same size.

    python benchmarks/tuning_profile.py [--runs 2] [--turns 4] [--profile-sets 4]

The EKF with the true ARW; the spread of the fitted Q between data sets against the 1σ the
NLL's curvature gives and the sandwich's (:func:`jaxnav.learn.standard_errors`, from the runs'
scores). Writes ``benchmarks/results/tuning_profile/summary.json``.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import parse_with_out, write_results  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402

from _tuning import data_parser, GRADE  # noqa: E402
from jaxnav.learn import standard_errors  # noqa: E402


def profile(runs: int, turns: int, seeds: int) -> dict:
    """How far the VRW's maximum-likelihood Q strays between data sets: for each of ``seeds``
    independent data sets (seed 1 is the recovery's), the EKF NLL at the true ARW over Q
    scales, its argmin from a quadratic fit in log Q, and the 1σ the curvature claims."""
    cfg = S.StudyConfig(scenario_kwargs={"turns": turns})
    setup = S.prepare(cfg)
    scales = np.array([0.7, 0.85, 1.0, 1.15, 1.3, 1.45, 1.6])

    def one_run(lq, d):  # one run's EKF NLL in log(Q / true Q) of the VRW
        model = setup.model.with_noise(vrw=GRADE.vrw * jnp.exp(0.5 * lq), arw=GRADE.arw)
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


def main(argv=None):
    ap = data_parser(__doc__)
    ap.add_argument("--profile-sets", type=int, default=4, help="independent data sets (at least 2)")
    args, out = parse_with_out(ap, argv, __file__)
    write_results(out, "summary", data=profile(args.runs, args.turns, args.profile_sets))


if __name__ == "__main__":
    main()
