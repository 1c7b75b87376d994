"""Speed of the post-processors on one core: WCF + end-matching of a 2 h, 100 Hz trajectory.

    python benchmarks/perf_post.py [--hours 2] [--rate 100] [--repeats 7]

Two solutions of a 720 000-epoch, 3-coordinate track: the WCF over the whole track as one
segment and over 10 s segments (720 of them, one batch), then end-matching of an outage every
10 s. The same formulas in NumPy (scipy.fft) run beside jaxnav's in the same process, on the
same data, and must agree. Compile and run time are reported separately (median of
``--repeats``). Pinned to one core. Writes ``benchmarks/results/perf_post/perf_post.{json,md}``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core, before XLA starts its threads
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402
import scipy.fft  # noqa: E402

from _common import first_and_median, results_dir, write_results  # noqa: E402
from jaxnav.post import end_match, wave_correlation  # noqa: E402



def numpy_wcf(a, b, threshold):
    n = a.shape[-2]
    s = np.linspace(0.0, 1.0, n)[:, None]
    la, lb = a[..., :1, :] + s * (a[..., -1:, :] - a[..., :1, :]), b[..., :1, :] + s * (b[..., -1:, :] - b[..., :1, :])
    g1, g2 = scipy.fft.rfft(a - la, axis=-2), scipy.fft.rfft(b - lb, axis=-2)
    den = np.abs(g1) * np.abs(g2)
    r = np.where(den > 0, (g1.real * g2.real + g1.imag * g2.imag) / np.where(den > 0, den, 1.0), 0.0)
    return 0.5 * (la + lb) + scipy.fft.irfft(np.where(r >= threshold, 0.5 * (g1 + g2), 0.0), n=n, axis=-2)


def numpy_end_match(t, x, spans, fixes):
    out = x.copy()
    for (a, b), (fa, fb) in zip(spans, fixes):
        i, j = np.searchsorted(t, [a, b])
        d0, d1 = fa - x[i], fb - x[j]
        sel = slice(i, j + 1)
        out[sel] += d0 + (d1 - d0) * ((t[sel] - a) / (b - a))[:, None]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", type=Path, default=None, help="output folder (default benchmarks/results/perf_post/)")
    args = ap.parse_args(argv)
    n = round(args.hours * 3600 * args.rate)
    rng = np.random.default_rng(0)
    t = np.arange(n) / args.rate
    truth = np.stack([1.85 * t, 10 * np.sin(t / 60), 0.1 * np.cos(t / 30)], axis=1)
    x1 = truth + np.cumsum(rng.normal(0, 1e-4, (n, 3)), axis=0)
    x2 = truth + np.cumsum(rng.normal(0, 1e-4, (n, 3)), axis=0)
    seg = round(10 * args.rate)
    m = n // seg
    spans = np.stack([t[:m * seg:seg], t[seg - 1:m * seg:seg]], axis=1)
    fixes = np.stack([truth[:m * seg:seg], truth[seg - 1:m * seg:seg]], axis=1)
    cases = {
        "WCF, one segment": (lambda: wave_correlation(x1, x2, 0.5), lambda: numpy_wcf(x1, x2, 0.5)),
        f"WCF, {m} segments of 10 s": (lambda: wave_correlation(x1[:m * seg].reshape(m, seg, 3), x2[:m * seg].reshape(m, seg, 3)),
                                       lambda: numpy_wcf(x1[:m * seg].reshape(m, seg, 3), x2[:m * seg].reshape(m, seg, 3), 0.5)),
        f"end-matching, {m} outages": (lambda: end_match(t, x1, spans, fixes), lambda: numpy_end_match(t, x1, spans, fixes)),
    }
    rows = []
    for name, (ours, ref) in cases.items():
        c, r = first_and_median(ours, args.repeats)
        np.testing.assert_allclose(np.asarray(ours()), ref(), atol=1e-8)
        _, rn = first_and_median(ref, args.repeats)
        rows.append({"case": name, "compile_s": c, "jaxnav_s": r, "numpy_s": rn, "numpy_over_jaxnav": rn / r})
    chain = lambda: end_match(t, wave_correlation(x1, x2, 0.5), spans, fixes)  # noqa: E731
    c, r = first_and_median(chain, args.repeats)
    rows.append({"case": "WCF + end-matching (the target: < 1 s)", "compile_s": c, "jaxnav_s": r, "numpy_s": None,
                 "numpy_over_jaxnav": None})
    lines = [f"# Post-processing speed, {n} epochs × 3 coordinates, one core", "",
             f"Medians of {args.repeats} runs after a first (compiling) call", "",
             "| case | compile [s] | jaxnav [s] | NumPy/SciPy [s] | NumPy / jaxnav |", "|---|---:|---:|---:|---:|"]
    for row in rows:
        np_s = "" if row["numpy_s"] is None else f"{row['numpy_s']:.3f}"
        ratio = "" if row["numpy_over_jaxnav"] is None else f"{row['numpy_over_jaxnav']:.1f}"
        lines.append(f"| {row['case']} | {row['compile_s']:.2f} | {row['jaxnav_s']:.3f} | {np_s} | {ratio} |")
    text = "\n".join(lines) + "\n"
    print(text)
    write_results(results_dir(__file__, args.out), "perf_post", text, {"epochs": n, "rows": rows})


if __name__ == "__main__":
    main()
