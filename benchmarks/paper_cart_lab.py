"""The report's cart laboratory study (§4, Figures 16-19): adaptive and NN-aided smoothers.

    python benchmarks/paper_cart_lab.py [--grades H764G HG1700-lab HG1900] [--every 2 3]
        [--q-scales 1 0.01] [--runs 5] [--q-adapt noise] [--also-adapt all scale] [--quick]

Per IMU (report Table 6), fix spacing (every 2nd mark: ~8 s outages; every 3rd: ~12 s) and
filter process noise (``--q-scales``: the filters' Q over the simulated sensor's; 1 = exact, as a
simulation knows it, 0.01 = 100x too small, as a lab filter may have it): EKS, UKS, AEKS, AUKS,
NN-AEKS and NN-AUKS on the same runs (:mod:`jaxnav.experiments.cart_lab`), and AEKS and AUKS
again under the other adaptations (``--also-adapt``: the report's eq 24 in all 21 components,
jaxnav's ScaleMatching), scored as the report scores them: the standard deviation of the 3-D
error at the skipped marks, pooled over the runs, on straight and on curved marks, ± its
leave-one-run-out jackknife s.e.; paired differences by the same jackknife. Writes
``benchmarks/results/paper_cart_lab/paper_cart_lab.{md,json}`` (the tables and the report's
findings beside jaxnav's with a verdict each) and ``fig16-19.png`` (the errors per method).
``--quick``: one IMU, every 2nd mark, 2 runs, EKS/AEKS/NN-AEKS; ``--replot``: rewrite the Markdown
and the figure from the JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402
from _common import pyplot, record_wall, write_results  # noqa: E402
from _verdict import part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402

from jaxnav.core.metrics import jackknife_se  # noqa: E402
from jaxnav.experiments import cart_lab as C  # noqa: E402

OUT = Path(__file__).parent / "results" / "paper_cart_lab"
# The smallest difference a comparison counts [cm]: a tenth of the marks' 1 cm σ, below which no
# bar of the report's Figures 16-19 differs (a 0.001 cm gain beyond 2 s.e. is no gain)
GAIN_CM = 0.1


def _paired(res, a, b, sec):
    """The difference of the pooled stds a − b [cm] on the same runs, and its jackknife s.e."""
    ea, eb = (np.asarray(res["methods"][m]["errors"]) for m in (a, b))
    curved, scored = np.asarray(res["curved"]), np.asarray(res["scored"])
    sel = scored & (curved if sec == "curved" else ~curved)
    diff = lambda idx=None: 100 * (C.section(ea, sel, idx) - C.section(eb, sel, idx))  # noqa: E731
    return diff(), jackknife_se(diff, ea.shape[0])


def _better(res, a, b, sec) -> str:
    """'yes' when a beats b by more than two standard errors and GAIN_CM, 'no' when it is worse by
    that, else 'tie'."""
    m, se = _paired(res, a, b, sec)
    if not np.isfinite(se):
        return "n/a"
    bar = max(2 * se, GAIN_CM)
    return "yes" if m < -bar else "no" if m > bar else "tie"


def findings(results: dict) -> list[str]:
    """The report's Figures 16-19 findings, each with jaxnav's verdict per configuration."""
    lines = []
    claims = [("AUKS beats AEKS, mostly in turns (report)", "AUKS", "AEKS"),
              ("NN aiding improves the AEKS (report)", "NN-AEKS", "AEKS"),
              ("NN aiding improves the AUKS (report)", "NN-AUKS", "AUKS"),
              ("Does adaptation pay? (the report runs only adaptive smoothers)", "AEKS", "EKS"),
              ("The report's eq 24 in all 21 components against q_mask", "AEKS [all]", "AEKS"),
              ("jaxnav's default (ScaleMatching) against the report's with q_mask", "AEKS [scale]", "AEKS")]
    for text, a, b in claims:
        if not any(a in r["methods"] and b in r["methods"] for r in results.values()):
            continue
        lines += ["", f"**{text}**. jaxnav, difference of the pooled std {a} − {b} [cm] on the same runs, "
                  "straight / curved:", ""]
        for key, res in results.items():
            if a in res["methods"] and b in res["methods"]:
                s, c = (_paired(res, a, b, sec) for sec in ("straight", "curved"))
                lines.append(f"- {key}: {s[0]:+.2f} ± {s[1]:.2f} / {c[0]:+.2f} ± {c[1]:.2f} → "
                             f"better on straights: {_better(res, a, b, 'straight')}, "
                             f"in turns: {_better(res, a, b, 'curved')}")
    lines += ["", "**H764G with NN-aided smoothing < 5 cm on straights at 8 s gaps, < 10 cm at 12 s; "
              "HG1700/HG1900 1-3 cm worse** (report). jaxnav, NN-AUKS straight std [cm]:", ""]
    def nn(res):
        return res["methods"].get("NN-AUKS") or res["methods"].get("NN-AEKS")

    for key, res in results.items():
        m, c = nn(res), res["config"]
        if not m:
            continue
        line = f"- {key}: {100 * m['straight']['std']:.2f} ± {100 * m['straight']['se']:.2f}"
        if c["grade"] == "H764G":
            limit = 5.0 if c["every"] == 2 else 10.0
            line += f" → under {limit:g} cm: {'yes' if 100 * (m['straight']['std'] + 2 * m['straight']['se']) < limit else 'no'}"
        else:
            ref = next((r for r in results.values() if r["config"]["grade"] == "H764G" and nn(r)
                        and r["config"]["every"] == c["every"] and r["config"]["q_scale"] == c["q_scale"]), None)
            if ref:
                d = 100 * (m["straight"]["std"] - nn(ref)["straight"]["std"])
                line += f" → {d:+.2f} cm against the H764G (1-3 cm worse: {'yes' if 1 <= d <= 3 else 'no'})"
        lines.append(line)
    return lines


def structured(results: dict) -> list[dict]:
    """The Figures 16-19 finding for benchmarks/findings.py, split into parts per configuration:
    each comparison in turns (paired difference [cm], any gain beyond 2 s.e.), and the AUKS's
    gain over the AEKS larger in turns than on straights."""
    parts, counts = [], {}
    for a, b in (("AUKS", "AEKS"), ("NN-AEKS", "AEKS"), ("NN-AUKS", "AUKS")):
        votes = []
        for key, r in results.items():
            if a in r["methods"] and b in r["methods"]:
                m, se = _paired(r, a, b, "curved")
                parts.append(part(f"{a} better than {b} in turns, {key}", -m, se, GAIN_CM))
                votes.append(_better(r, a, b, "curved"))
                if (a, b) == ("AUKS", "AEKS"):
                    st = _paired(r, a, b, "straight")
                    parts.append(part(f"AUKS's gain larger in turns than on straights, {key}", st[0] - m,
                                      float(np.hypot(se, st[1])), GAIN_CM))
        counts[a, b] = (votes.count("yes"), votes.count("no"), len(votes))
    if not all(n for _, _, n in counts.values()):
        return []
    measured = "; ".join(f"{a} better than {b} in turns in {y} of {n} configurations, worse in {w}"
                         for (a, b), (y, w, n) in counts.items())
    return [{"claim": "Cart lab: AUKS beats AEKS, mostly in turns; NN aiding improves both (Figs 16-19)",
             "measured": measured, "parts": parts, "verdict": rule(parts),
             "experiment": "paper_cart_lab.py: 5 paired runs per IMU, fix spacing and filter-Q scale, the report's "
                           "pooled 3-D std at its 40/30 and 45/45 comparisons, the UKF at the report's α = 0.15"},
            *levels(results)]


def levels(results: dict) -> list[dict]:
    """The accuracy levels of Figures 16-19: the NN-aided smoother's straight-fix RMS [cm] under
    the report's bounds on the H764G, and the other IMUs 1-3 cm (2 ± 1) above it."""
    def nn(res):
        return res["methods"].get("NN-AUKS") or res["methods"].get("NN-AEKS")

    parts, measured = [], []
    for key, res in results.items():
        m, c = nn(res), res["config"]
        if not m:
            continue
        v, se = 100 * m["straight"]["std"], 100 * m["straight"]["se"]
        measured.append(f"{key} {v:.2f} ± {se:.2f}")
        if c["grade"] == "H764G":
            limit = 5.0 if c["every"] == 2 else 10.0
            parts.append(part(f"under {limit:g} cm, {key}", limit - v, se, 0.0))
            continue
        ref = next((nn(r) for r in results.values() if r["config"]["grade"] == "H764G" and nn(r)
                    and r["config"]["every"] == c["every"] and r["config"]["q_scale"] == c["q_scale"]), None)
        if ref:
            d = v - 100 * ref["straight"]["std"]
            parts.append(part(f"1-3 cm above the H764G, {key}", d - 2.0, float(np.hypot(se, 100 * ref["straight"]["se"])),
                              1.0, "closeness"))
    if not parts:
        return []
    return [{"claim": "Cart lab: H764G with NN-aided smoothing < 5 cm on straights at 8 s gaps, < 10 cm at 12 s; "
                      "HG1700/HG1900 1-3 cm worse (Figs 16-19)",
             "measured": "NN-aided smoother, straight-mark pooled std [cm]: " + "; ".join(measured),
             "parts": parts, "verdict": rule(parts),
             "experiment": "paper_cart_lab.py: 5 runs per IMU, fix spacing and filter-Q scale; the report's pooled "
                           "3-D std at the skipped straight marks, ± its jackknife s.e."}]


def table(key: str, res: dict) -> list[str]:
    c = res["config"]
    lines = ["", f"## {key}: {c['grade']}, fix every {c['every']} marks, filter Q × {c['q_scale']:g}, "
             f"{res['runs']} runs ({res['scored_marks']} scored marks, {res['curved_marks']} curved)", "",
             "| smoother | straight std [cm] | curved std [cm] | straight / curved RMS [cm] | compile [s] | "
             "run [s per run] |", "|---|---|---|---|---|---|"]
    for m, s in res["methods"].items():
        f = lambda d: f"{100 * d['std']:.2f} ± {100 * d['se']:.2f}"  # noqa: E731
        lines.append(f"| {m} | {f(s['straight'])} | {f(s['curved'])} | {100 * s['straight']['rms']:.2f} / "
                     f"{100 * s['curved']['rms']:.2f} | {s['compile_s']:.0f} | {s['run_s'] / res['runs']:.1f} |")
    return lines


def plot(path: Path, results: dict) -> None:
    plt = pyplot()
    keys = list(results)
    cols = min(len(keys), 6)
    rows = -(-len(keys) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols + 1, 3.0 * rows), squeeze=False, layout="constrained",
                             sharey="row")
    for ax in axes.ravel()[len(keys):]:
        ax.set_visible(False)
    for ax, key in zip(axes.ravel(), keys):
        res = results[key]
        names = list(res["methods"])
        x = np.arange(len(names))
        for j, sec in enumerate(("straight", "curved")):
            mean = [100 * res["methods"][n][sec]["std"] for n in names]
            se = [100 * res["methods"][n][sec]["se"] for n in names]
            ax.bar(x + (j - 0.5) * 0.38, mean, 0.38, yerr=se, label=sec, color=f"C{j}")
        ax.set_xticks(x, names, rotation=45, ha="right", fontsize=8)
        ax.set_title(key, fontsize=8)
    for row in axes:
        row[0].set_ylabel("3-D error std at\nskipped marks [cm]")
    axes[0, 0].legend(fontsize=8)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grades", nargs="+", default=list(C.GRADES))
    ap.add_argument("--every", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--q-scales", type=float, nargs="+", default=[1.0, 0.01])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--window", type=int, default=C.CartLabConfig.window)
    ap.add_argument("--q-adapt", choices=C.Q_ADAPT, default="noise", help="the adaptation of every adaptive smoother")
    ap.add_argument("--also-adapt", nargs="*", choices=C.Q_ADAPT, default=["all", "scale"],
                    help="AEKS and AUKS again under these adaptations")
    ap.add_argument("--methods", nargs="+", default=list(C.METHODS), choices=list(C.METHODS))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown and figure from the JSON in --out")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    if a.quick:
        a.grades, a.every, a.q_scales, a.runs, a.methods = ["HG1900"], [2], [0.01], 3, ["EKS", "AEKS", "NN-AEKS"]
    a.out.mkdir(parents=True, exist_ok=True)
    if a.replot:
        data = json.loads((a.out / "paper_cart_lab.json").read_text())
        write(a.out, data["results"], data["header"], data.get("machine"))  # measured there, not now
        return
    results, t0 = {}, time.perf_counter()
    for q in a.q_scales:
        for grade in a.grades:
            for every in a.every:
                cfg = C.CartLabConfig(grade=grade, every=every, q_scale=q, window=a.window, q_adapt=a.q_adapt,
                                      also_adapt=tuple(a.also_adapt), methods=tuple(a.methods))
                key = f"{grade}, every {every}, Q x {q:g}"
                results[key] = C.run(cfg, runs=a.runs, chunk=a.runs, progress=False)
                print("\n".join(table(key, results[key])), flush=True)
    where = {"noise": f"by covariance matching (window {a.window} fixes) in the components with process noise (δv, ψ)",
             "all": f"by covariance matching (window {a.window} fixes) in all 21 components",
             "scale": "by ScaleMatching over all fixes"}
    also = "; ".join(f"[{q}]: Q adapted {where[q]}" for q in a.also_adapt if q != a.q_adapt)
    write(a.out, results, f"Wall {time.perf_counter() - t0:.0f} s. UKF α = {C.CartLabConfig.alpha}. Q adapted "
          f"{where[a.q_adapt]}" + (f"; {also}." if also else "."))
    record_wall(a.out, __file__, time.perf_counter() - t0, a.quick)


def write(out: Path, results: dict, header: str, machine: dict | None = None) -> None:
    """The Markdown (tables, findings), the JSON and the figure, from the results."""
    lines = ["# The report's cart laboratory study, jaxnav", "", header]
    for key, res in results.items():
        lines += table(key, res)
    lines += ["", "# The report's findings beside jaxnav's"] + findings(results)
    text = "\n".join(lines) + "\n"
    print(text)
    data = {"header": header, "results": results, "findings": structured(results)}
    write_results(out, "paper_cart_lab", text, data={**data, **({"machine": machine} if machine else {})})
    plot(out / "fig16-19.png", results)


if __name__ == "__main__":
    main()
