"""Parallel-in-time against sequential Kalman filtering and smoothing, on this machine.

    python benchmarks/perf_parallel.py [--lengths 1000 10000 100000] [--quick]

A 4-state constant-velocity target observed in position (a linear model, so both are exact and
equal): the sequential EKF + RTS (``lax.scan``, T dependent steps) against
``parallel_kalman_filter`` + ``parallel_rts`` (``associative_scan``, O(log T) depth, about twice
the arithmetic). Compile and run times separately, medians of alternated calls, and the largest
difference between the two. Its O(log T) depth is for many cores on one record (a GPU); on a
2-core CPU it can only win by its batched arithmetic.
Writes ``benchmarks/results/perf_parallel/perf_parallel.{md,json}``.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import compile_timed, record_wall, results_dir, timed_alternately, write_results  # noqa: E402

F = np.array([[1, 0, 0.1, 0], [0, 1, 0, 0.1], [0, 0, 1, 0], [0, 0, 0, 1]], float)
H = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
MODEL = jn.GaussianSSM(f=lambda x: jnp.asarray(F) @ x, h=lambda x: jnp.asarray(H) @ x, Q=1e-3 * np.eye(4),
                       R=0.25 * np.eye(2))
PRIOR = jn.Gaussian(jnp.zeros(4), jnp.eye(4))


def sequential(ys):
    f = jn.ekf(MODEL, PRIOR, ys)
    s = jn.rts(MODEL, PRIOR, f)
    return s.mean, s.cov


def parallel(ys):
    s = jn.parallel_rts(MODEL, PRIOR, ys)
    return s.mean, s.cov


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lengths", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--quick", action="store_true", help="T = 1000 only")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if args.quick:
        args.lengths = [1000]
    t0 = time.perf_counter()
    out = results_dir(__file__, args.out)
    rows = []
    for T in args.lengths:
        ys = jnp.asarray(np.random.default_rng(T).normal(size=(T, 2)))
        cs, c_seq = compile_timed(sequential, ys)
        cp, c_par = compile_timed(parallel, ys)
        t = timed_alternately({"seq": (cs, (ys,)), "par": (cp, (ys,))}, repeats=5)
        diff = float(max(np.abs(np.asarray(a) - np.asarray(b)).max() for a, b in zip(t["seq"][1], t["par"][1])))
        rows.append({"T": T, "compile_seq_s": c_seq, "compile_par_s": c_par, "run_seq_s": t["seq"][0],
                     "run_par_s": t["par"][0], "max_diff": diff})
        print(rows[-1], flush=True)
    lines = ["# Parallel-in-time against sequential Kalman smoothing", "",
             "Written by `benchmarks/perf_parallel.py`: a 4-state linear model, the EKF + RTS (`lax.scan`) against "
             "`parallel_rts` (its filter and smoother by `associative_scan`), on "
             f"{jax.devices()[0].platform.upper()}, {jax.device_count()} device(s). Run times are medians of 5 "
             "alternated calls.", "",
             "| T | compile sequential [s] | compile parallel [s] | run sequential [s] | run parallel [s] | parallel / sequential | max difference |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['T']} | {r['compile_seq_s']:.2f} | {r['compile_par_s']:.2f} | {r['run_seq_s']:.4f} | {r['run_par_s']:.4f} | "
              f"{r['run_par_s'] / r['run_seq_s']:.2f} | {r['max_diff']:.1e} |" for r in rows]
    text = "\n".join(lines) + "\n"
    write_results(out, "perf_parallel", text, {"rows": rows})
    print(text)
    record_wall(out, __file__, time.perf_counter() - t0, args.quick)


if __name__ == "__main__":
    main()
