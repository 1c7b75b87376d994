"""Gradient cost of the INS UKF's likelihood, against the floor and the peers.

    python benchmarks/tuning_cost.py

The negative log-likelihood of the fixes of one run of the full 885 s meander (50 Hz IMU, 1 Hz
RTK) and its gradient in (log VRW, log ARW, α), each in a fresh process: compile and run
seconds (median of 3) and peak resident memory, and their ratio. Then the least ratio any
checkpointing scheme could reach (``step_floor``: one step's reverse timed with every residual
at hand), and the same ratio for the peers on one model all can run (Lorenz-96 of
``perf_gaussian.py``, 21 states, 5000 steps): the UKF of jaxnav and dynamax, the EKF of jaxnav,
dynamax and cuthbert, in the same process on the same data. A peer's ratio means little alone
(a slow forward pass makes a small ratio), so its seconds are printed too. Writes
``benchmarks/results/tuning_cost/summary.json``.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)
import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import resource  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import parse_with_out, write_results  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from _common import compile_timed, timed, timed_pair  # noqa: E402
from _tuning import GRADE, nll_fn  # noqa: E402
from jaxnav.core.linearization import Unscented  # noqa: E402
from jaxnav.filters.gaussian import filter_step  # noqa: E402
from jaxnav.learn import alpha_to_raw  # noqa: E402


def _cost(kind: str) -> dict:
    jax.config.update("jax_enable_x64", True)
    cfg = S.StudyConfig()
    setup = S.prepare(cfg)
    data = jax.jit(lambda k: S.simulate_run(k, setup))(jax.random.PRNGKey(0))[:3]
    nll = nll_fn(setup)
    f = nll if kind == "forward" else jax.value_and_grad(nll)
    p = jnp.array([np.log(GRADE.vrw), np.log(GRADE.arw), float(alpha_to_raw(0.5))])
    c, compile_s = compile_timed(f, p, *data)
    return {"compile_s": compile_s, "run_s": timed(c, p, *data, repeats=3)[0], "steps": setup.T,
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
        c, row[kind + "_compile_s"] = compile_timed(g, p0)
        row[kind + "_s"], val = timed(c, p0, repeats=repeats)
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

    out = {}
    for fix in (False, True):
        observed = jnp.full((3,), fix)

        def step(p, m, P, observed=observed):
            model = setup.model.with_noise(vrw=jnp.exp(p[0]), arw=jnp.exp(p[1]))
            (m, P), outs = filter_step(model, method, (m, P), (u, jnp.zeros(3), observed))
            return m, P, outs.log_likelihood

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
        f, r = (s / repeats for s in timed_pair(forward, (p, prior.mean, prior.cov), reverse, (vjp,)))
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    args, out = parse_with_out(ap, argv, __file__)
    summary = {"cost": cost(), "step_floor": step_floor(), "peer_cost": peer_cost()}
    write_results(out, "summary", data=summary)


if __name__ == "__main__":
    main()
