"""Does the cart lab's NN aid help once it has more to learn from? The report trains its network
on the run's own fixes; here it is also trained beforehand on the fixes of 1 and of 4 other runs
of the same course, and tested on the held-out run (Figures 16-19: "NN aiding improves both").

    python benchmarks/paper_cart_nn.py [--grade H764G] [--every 2 3] [--q-scale 0.01] [--runs 5]
                                       [--out DIR] [--quick]

Per setting, on paper_cart_lab.py's runs and seeds (run r sees the same data in every smoother):
AEKS and AUKS (no network), and NN-AEKS and NN-AUKS whose network starts untrained (0 other
runs: the report's, as paper_cart_lab runs it) or trained by Levenberg-Marquardt on the
(features, innovation) pairs of the fixes of the 1 or 4 runs before r (cyclically), with those
pairs in its buffer, then trained on at each fix as before. Filter Q × ``--q-scale`` against the
sensor's (the default 0.01 gives the adaptation something to correct). Scores are the report's:
the 3-D std at the skipped marks pooled over runs, straight and curved, with leave-one-run-out
jackknife standard errors; differences are paired the same way. Writes DIR/paper_cart_nn.md and
.json (a findings row for the claim).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from _common import record_wall, results_dir, write_results  # noqa: E402
from _verdict import part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402
from jaxnav.core.metrics import jackknife_se  # noqa: E402
from jaxnav.core.montecarlo import run_keys, run_keys_of  # noqa: E402
from jaxnav.experiments import cart_lab as C  # noqa: E402
from jaxnav.filters.nn_adaptive import Pairs  # noqa: E402
from jaxnav.learn.network import Network, fit_network  # noqa: E402

CLAIM = "Cart lab: AUKS beats AEKS, mostly in turns; NN aiding improves both (Figs 16-19)"
TRAINED_ON = (0, 1, 4)  # other runs the network trains on before the held-out one
PRETRAIN_STEPS = 50  # Levenberg-Marquardt iterations on the other runs' pairs
GAIN_CM = 0.1  # paper_cart_lab's bar: a gain must exceed it and 2 s.e.


def pretrained(pairs, others: list[int], fixes: np.ndarray, buffer: int):
    """(network, Pairs) trained on the fix pairs of runs ``others``."""
    X = jnp.concatenate([pairs[0][o][fixes] for o in others])
    V = jnp.concatenate([pairs[1][o][fixes] for o in others])
    return _fit(Network(9, 3, key=jax.random.PRNGKey(0)), X, V).params, Pairs.of(X, V, buffer=buffer)


@jax.jit
def _fit(net, X, V):
    return fit_network(net, X, V, max_steps=PRETRAIN_STEPS)


def setting(cfg: C.CartLabConfig, runs: int, plains, trained_on) -> dict:
    """Errors (runs, 27, 3) [m] of each smoother of the setting, by name."""
    setup = C.prepare(cfg)
    keys = run_keys_of(0, runs)
    fixes = np.flatnonzero(~np.asarray(setup.scored))  # stored marks with a fix
    errors = {}
    for plain in plains:
        errors[plain] = np.asarray(run_keys(C.smoother(cfg, plain), (setup,), keys, chunk=runs, progress=False)[0])
        nn = f"NN-{plain}"
        fn = C.smoother(cfg, nn)
        (err, pairs), _ = run_keys(dataclasses.replace(fn, with_pairs=True), (setup,), keys, chunk=runs,
                                   progress=False)
        errors[f"{nn} (0)"] = np.asarray(err)
        for n in trained_on[1:]:
            out = [run_keys(fn, (setup, pretrained(pairs, [(r - i) % runs for i in range(1, n + 1)], fixes,
                                                   cfg.buffer)), keys[r:r + 1], chunk=1, progress=False)[0][0]
                   for r in range(runs)]
            errors[f"{nn} ({n})"] = np.asarray(out)
    return {"errors": errors, "scored": np.asarray(setup.scored).tolist(), "curved": np.asarray(setup.curved).tolist()}


def paired(res: dict, a: str, b: str, sec: str) -> tuple[float, float]:
    """The pooled std of a less b's [cm] on the same runs, and its jackknife s.e."""
    ea, eb = (np.asarray(res["errors"][m]) for m in (a, b))
    curved, scored = np.asarray(res["curved"]), np.asarray(res["scored"])
    sel = scored & (curved if sec == "curved" else ~curved)
    diff = lambda idx=None: 100 * (C.section(ea, sel, idx) - C.section(eb, sel, idx))  # noqa: E731
    return diff(), jackknife_se(diff, ea.shape[0])


def findings(data: dict) -> list[dict]:
    parts, gains = [], []
    for key, res in data["settings"].items():
        for plain in data["plains"]:
            for n in data["trained_on"]:
                d, se = paired(res, f"NN-{plain} ({n})", plain, "curved")
                parts.append(part(f"NN-{plain} trained on {n} other runs better than {plain} in turns ({key})",
                                  -d, se, GAIN_CM))
                gains.append(f"{key}: NN-{plain} ({n}) {-d:+.2f} ± {se:.2f} cm")
    return [{"claim": CLAIM, "measured": "NN-aided against plain adaptive smoother, curved std gain [cm] (positive: NN "
                                         "better): " + "; ".join(gains),
             "parts": parts, "verdict": rule(parts),
             "experiment": "paper_cart_nn.py: the network trained on 0, 1 and 4 other runs' fix pairs before the "
                           "held-out run, paired against AEKS and AUKS on paper_cart_lab's runs; standing in "
                           + ("after a fit reached σ² (the report's threshold)" if data.get("threshold", True)
                              else "after any fit (no threshold)")}]


def markdown(data: dict) -> str:
    md = [f"# The cart lab's NN aid trained on other runs ({data['runs']} runs{', quick' if data['quick'] else ''})", "",
          f"{data['grade']}, filter Q × {data['q_scale']:g}; the network stands in "
          + ("only after a fit that reached the fixes' noise σ² (the report's threshold)" if data.get("threshold", True)
             else "after any fit (no threshold)") + ". Pooled 3-D std at the skipped marks [cm] ± jackknife "
          "s.e.; 'NN-AEKS (n)': the network trained on the fixes of n other runs before the held-out run. Gain: "
          "the plain adaptive smoother's std less the NN-aided one's, paired (positive: the network helps).", ""]
    for key, res in data["settings"].items():
        md += [f"## {key}", "", "| smoother | straight std | curved std | gain, straight | gain, curved |",
               "|---|---:|---:|---:|---:|"]
        curved, scored = np.asarray(res["curved"]), np.asarray(res["scored"])
        for name, err in res["errors"].items():
            err = np.asarray(err)
            cells = []
            for sel in (scored & ~curved, scored & curved):
                s = C.scores(err, sel)
                cells.append(f"{100 * s['std']:.2f} ± {100 * s['se']:.2f}")
            plain = name.split(" ")[0].removeprefix("NN-")
            gains = ["", ""] if name == plain else [
                "{:+.2f} ± {:.2f}".format(-d, se) for d, se in (paired(res, name, plain, s) for s in ("straight", "curved"))]
            md.append(f"| {name} | {cells[0]} | {cells[1]} | {gains[0]} | {gains[1]} |")
        md.append("")
    f = data["findings"][0]
    md += [f"**Verdict on '{CLAIM}'**, its NN part: {f['verdict']}.", "", f"Wall time {data['wall_s']:.0f} s."]
    return "\n".join(md)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grade", default="H764G", choices=list(C.GRADES))
    ap.add_argument("--every", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--q-scale", type=float, default=0.01)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", default=None, help="results folder (default benchmarks/results/paper_cart_nn)")
    ap.add_argument("--plain", nargs="+", default=["AEKS", "AUKS"], choices=["AEKS", "AUKS"],
                    help="the adaptive smoothers, each beside its NN-aided one (default both)")
    ap.add_argument("--no-threshold", action="store_true",
                    help="let the network stand in after any fit (the default keeps the report's rule: only after a "
                         "fit that reached the fixes' noise σ²)")
    ap.add_argument("--quick", action="store_true", help="HG1900, every 2nd mark, 3 runs, AEKS, trained on 0-2 runs")
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown from the JSON, no runs")
    a = ap.parse_args(argv)
    out = results_dir(__file__, a.out)
    if a.replot:
        data = json.loads((out / "paper_cart_nn.json").read_text())
    else:
        trained_on = TRAINED_ON
        if a.quick:
            a.grade, a.every, a.runs, a.plain, trained_on = "HG1900", [2], 3, ["AEKS"], (0, 1, 2)
        if max(trained_on) >= a.runs:
            raise SystemExit(f"--runs must exceed {max(trained_on)} (the other runs a network trains on)")
        t0 = time.perf_counter()
        settings = {f"every {e}": setting(C.CartLabConfig(grade=a.grade, every=e, q_scale=a.q_scale,
                                                          stop_at_noise=not a.no_threshold), a.runs, a.plain,
                                          trained_on) for e in a.every}
        data = {"grade": a.grade, "q_scale": a.q_scale, "runs": a.runs, "quick": a.quick, "plains": a.plain,
                "threshold": not a.no_threshold,
                "trained_on": list(trained_on), "settings": settings, "wall_s": time.perf_counter() - t0}
    data["findings"] = findings(data)
    write_results(Path(out), "paper_cart_nn", markdown(data), data)
    if not a.replot:
        record_wall(Path(out), __file__, data["wall_s"], a.quick)
    print(markdown(data))


if __name__ == "__main__":
    main()
