"""Cost of the adaptive layer on the 21-state INS, and of an NN-aided smoother over a cart-lab run.

    python benchmarks/perf_adaptive.py [--runs 8] [--calls 5]
    taskset -c 0 python benchmarks/perf_adaptive.py      # the one-core figure of the NN-AUKS

1. The INS model on the cart-lab course (100 Hz, 108 s, a fix every 2nd mark), ``--runs`` runs
   vmapped: EKF against AEKF and UKF against AUKF, the same data, called alternately; median
   seconds, ratio adaptive / plain, compile seconds separately. Both store the mark epochs.
2. NN-AUKS (filter, in-scan Levenberg-Marquardt training at each fix, unscented RTS) over one
   cart-lab run: compile and run seconds separately, and their sum.

Writes ``benchmarks/results/perf_adaptive/perf_adaptive.{md,json}``.
"""

from __future__ import annotations

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

from _common import Report, parse_with_out, timed_pair  # noqa: E402
import jaxnav as jn  # noqa: E402
from jaxnav.experiments import cart_lab as C  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--calls", type=int, default=5)
    ap.add_argument("--grade", default="HG1900")
    a, folder = parse_with_out(ap, argv, __file__)
    say = Report()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    setup = C.prepare(C.CartLabConfig(grade=a.grade))
    keys = jax.random.split(jax.random.PRNGKey(0), a.runs)
    data = jax.jit(jax.vmap(lambda k: C.simulate_run(k, setup)))(keys)
    cm = jn.CovarianceMatching(window=4, q_mask=setup.noise_mask)
    K, mask, model = setup.K, setup.fix_mask, setup.model
    say(f"INS on the cart-lab course: {setup.T} IMU steps, {int(mask.sum())} fixes, {a.runs} runs vmapped, "
        f"{cores} core(s)")
    out = {"runs": a.runs, "steps": setup.T, "cores": cores, "pairs": {}}
    for name, lin in (("EKF", jn.Extended()), ("UKF", jn.Unscented())):
        def plain(d):
            return jax.vmap(lambda p, y, u: jn.gaussian_filter(model, p, y, method=lin, us=u, mask=mask,
                                                               save_every=K).mean)(*d)

        def adaptive(d):
            return jax.vmap(lambda p, y, u: jn.adaptive_filter(model, p, y, method=lin, adaptive=cm, us=u, mask=mask,
                                                               save_every=K).mean)(*d)

        t = time.perf_counter()
        tp, ta = timed_pair(plain, (data,), adaptive, (data,), calls=a.calls)
        total = time.perf_counter() - t
        per = 1e6 / (a.runs * setup.T)
        say(f"{name}: plain {tp:.2f} s ({tp * per:.1f} µs/step/run), adaptive {ta:.2f} s ({ta * per:.1f} µs/step/run); "
            f"ratio {ta / tp:.2f} (target ≤ 1.3); both compiled and called {a.calls}× in {total:.0f} s")
        out["pairs"][name] = {"plain_s": tp, "adaptive_s": ta, "ratio": ta / tp}

    cfg = C.CartLabConfig(grade=a.grade)
    run = C.smoother(cfg, "NN-AUKS")
    f = jax.jit(lambda k: run(k, setup))
    t = time.perf_counter()
    compiled = f.lower(keys[0]).compile()
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    err = jax.block_until_ready(compiled(keys[0]))
    run_s = time.perf_counter() - t
    say(f"NN-AUKS over one cart-lab run ({setup.T * 0.01:.0f} s at 100 Hz, {int(mask.sum())} fixes, training in the "
        f"scan): compile {compile_s:.1f} s, run {run_s:.1f} s, total {compile_s + run_s:.1f} s on {cores} core(s) "
        f"(target < 30 s on one core); RMS error at the marks {100 * float(jnp.sqrt(jnp.mean(err**2))):.1f} cm")
    out["nn_auks"] = {"compile_s": compile_s, "run_s": run_s}
    say.write(folder, "perf_adaptive", "Cost of the adaptive layer and of the NN-AUKS", data=out)


if __name__ == "__main__":
    main()
