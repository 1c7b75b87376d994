"""Does a small α degrade the UKF, or only the rounding of its sigma points? The report's
Figure 6 finds α ≪ 0.15 worse; paper_simulation.py measured a +0.3 to +2.9 % effect at
α = 0.0005 that moved by up to 2 points under rounding-level code changes.

    python benchmarks/paper_ukf_alpha.py [--runs 20] [--workers N] [--out DIR] [--quick] [--replot]

The scaled UT weights each point's deviation from the centre by 1/(2α²(n+κ)), 1/α² in all
(4·10⁶ at α = 0.0005). Held as absolute latitudes in radians, each transformed point carries
a rounding of ~1e-16 rad (0.7 nm), which those weights lift to ~0.3 mm of mean per IMU step.
jaxnav's INS now forms its points as offsets from the mean's latitude and longitude
(``InsModel.transition_points``), so they differ without that rounding. One factor at a time,
on Figure 6's settings and seeds (HG1700, meander, degraded GPS over 0-10 km baselines, fixes
every 1 and 5 s; run r sees the same data in every variant):

- **relative**: jaxnav's form, at α = 0.0005, 0.001, 0.01 and 0.15;
- **absolute**: the points as absolute states (the generic form, as before), the same αs;
- **reversed**: either form at α = 0.0005 with the sigma points summed in the reverse order,
  which changes only the rounding.

Also, per step and without noise, the UT's mean against its α → 0 limit, the second-order
Taylor mean from autodiff's Hessian: the rounding each form adds per step. Writes
DIR/paper_ukf_alpha.md and .json (with the ``findings`` row of benchmarks/results/FINDINGS.md).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from _common import pct, record_wall, results_dir, study_parser, write_results  # noqa: E402
from _verdict import part  # noqa: E402
from _verdict import verdict as rule  # noqa: E402
from jaxnav.core.linearization import Unscented  # noqa: E402
from jaxnav.core.metrics import paired_reduction  # noqa: E402
from jaxnav.core.model import Wrapped  # noqa: E402
from jaxnav.core.montecarlo import monte_carlo  # noqa: E402
from jaxnav.core.sigma_points import ScaledSigmaPoints  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments.metrics import pre_update_errors  # noqa: E402

ALPHAS = (0.0005, 0.001, 0.01, 0.15)
BASELINES = (0.0, 2500.0, 5000.0, 7500.0, 10000.0)
INTERVALS = (1.0, 5.0)
CLAIM = "α ≪ 0.15 (0.0005, 0.001, 0.01) degrades the UKF (Fig 6)"
VARIANTS = tuple((form, a, False) for form in ("relative", "absolute") for a in ALPHAS) + (
    ("relative", 0.0005, True), ("absolute", 0.0005, True))


class Absolute(Wrapped):
    """The INS with its sigma points through the generic form: absolute states, as before."""

    def transition(self, x, u):
        return self.model.transition(x, u)


class ReversedOrder(ScaledSigmaPoints):
    """The scaled rule with its non-centre points in the reverse order (equal weights: the same
    transform, summed in another order)."""

    def offsets(self, L):
        d = super().offsets(L)
        return jnp.concatenate([d[:1], d[:0:-1]])


def name(v) -> str:
    form, a, rev = v
    return f"{form} α={a:g}" + (" reversed" if rev else "")


def variant(setup, v):
    form, a, rev = v
    rule_ = (ReversedOrder if rev else ScaledSigmaPoints)(alpha=a)
    model = setup.model if form == "relative" else Absolute(setup.model)
    return eqx.tree_at(lambda s: s.model, setup, model), Unscented(rule_)


@dataclasses.dataclass(frozen=True)
class Scores:
    """One run, every variant on the same data: {name: pre-update 3-D errors (J,)} (hashable
    by value, as monte_carlo wants: the variants are static)."""

    variants: tuple

    def __call__(self, key, setup):
        prior, ys, us, _ = S.simulate_run(key, setup)
        out = {}
        for v in self.variants:
            st, method = variant(setup, v)
            out[name(v)] = pre_update_errors(st, S.run_filter(st, method, prior, ys, us))
        return out


def per_step(setup) -> list[dict]:
    """Each form's UT mean against the α → 0 limit for the prior at the meander's start, one IMU
    step: the largest position difference [m]."""
    prior, _, us, _ = S.simulate_run(jax.random.PRNGKey(0), setup)
    m, P, model = prior.mean, prior.cov, setup.model
    u = jax.tree_util.tree_map(lambda a: a[100], us)
    fm = model.transition(m, u)
    hess = jax.hessian(lambda d: model.local(fm, model.transition(model.retract(m, d), u)))(jnp.zeros(21))
    L = jnp.linalg.cholesky(P)
    second = np.asarray(0.5 * jnp.einsum("kij,ia,ja->k", hess, L, L)[:3])
    rows = []
    for a in ALPHAS:
        row = {"alpha": a}
        for form, mod in (("relative", model), ("absolute", Absolute(model))):
            mean = eqx.filter_jit(Unscented(ScaledSigmaPoints(alpha=a)).predict)(mod, m, P, u)[0]
            row[form] = float(np.abs(np.asarray(model.local(fm, mean)[:3]) - second).max())
        rows.append(row)
    return rows


def run(args) -> dict:
    runs = 4 if args.quick else args.runs
    intervals, baselines = (INTERVALS[:1], BASELINES[::4]) if args.quick else (INTERVALS, BASELINES)
    pool = S.worker_pool(args.workers) if args.workers > 1 else None
    settings, timing_log = [], []
    try:
        for iv in intervals:
            for b in baselines:
                cfg = S.StudyConfig(interval=iv, baseline=b, filters=("UKF",),
                                    scenario_kwargs={"turns": 4} if args.quick else {})
                setup = S.prepare(cfg)
                t = time.perf_counter()
                raw, timing = monte_carlo(Scores(VARIANTS), (setup,), runs=runs, chunk=min(runs, 10), seed=0,
                                          progress=False, pool=pool)
                curved = np.asarray(setup.curved)
                settings.append({"interval": iv, "baseline": b, "per_run_std": {
                    k: e[:, curved].std(axis=1, ddof=1).tolist() for k, e in raw.items()}})
                timing_log.append([iv, b, time.perf_counter() - t, timing.compile_s])
                print(f"  {iv:g} s, {b / 1000:g} km: {time.perf_counter() - t:.0f} s (compile {timing.compile_s:.0f} s)",
                      file=sys.stderr)
    finally:
        if pool is not None:
            pool.shutdown()
    return {"runs": runs, "quick": args.quick, "settings": settings, "log": timing_log,
            "per_step": per_step(S.prepare(S.StudyConfig()))}


def gain(s: dict, a: str, b: str) -> tuple[float, float]:
    """Paired reduction [%] of the curved per-run std of variant b against a (positive: a worse)."""
    return paired_reduction(s["per_run_std"][a], s["per_run_std"][b])


def findings(data: dict) -> list[dict]:
    sets = data["settings"]
    parts = [part(f"α = {a:g} worse than 0.15 at {s['interval']:g} s, {s['baseline'] / 1000:g} km (curved)",
                  *gain(s, f"relative α={a:g}", "relative α=0.15"), 5.0)
             for a in ALPHAS[:-1] for s in sets]
    rel = [gain(s, "relative α=0.0005", "relative α=0.15") for s in sets]
    ab = [gain(s, "absolute α=0.0005", "absolute α=0.15") for s in sets]
    return [{"claim": CLAIM,
             "measured": (f"points relative to the mean's latitude (rounding-safe, jaxnav's form): α = 0.0005 against "
                          f"0.15, curved std {min(g[0] for g in rel):+.2f} % to {max(g[0] for g in rel):+.2f} % over "
                          f"{len(sets)} settings; as absolute radians (the form before): {min(g[0] for g in ab):+.1f} % "
                          f"to {max(g[0] for g in ab):+.1f} %"),
             "parts": parts, "verdict": rule(parts),
             "experiment": ("paper_ukf_alpha.py: Figure 6's settings and seeds, one factor varied: the sigma points "
                            "as offsets from the mean's latitude or as absolute radians, and their order reversed")}]


def markdown(data: dict) -> str:
    sets = data["settings"]
    md = [f"# UKF α against the rounding of its sigma points ({data['runs']} paired runs per setting"
          f"{', quick' if data['quick'] else ''})", "",
          "HG1700 on the meander, degraded GPS (Figure 6's settings and seeds). Curved-fix std of the pre-update 3-D "
          "error [cm], run-averaged; changes are paired reductions against α = 0.15 of the same form (positive: the "
          "small α worse), with their standard errors.", "",
          "## Per step: the UT mean against its α → 0 limit", "",
          "Largest position difference [m] from the second-order Taylor mean (autodiff Hessian), one IMU step from "
          "the prior at the meander's start.", "", "| α | relative (jaxnav) | absolute radians |", "|---:|---:|---:|"]
    md += [f"| {r['alpha']:g} | {r['relative']:.2g} | {r['absolute']:.2g} |" for r in data["per_step"]]
    md += ["", "## Monte Carlo: curved std [cm]", "",
           "| interval | baseline | " + " | ".join(f"rel. α={a:g}" for a in ALPHAS) + " | "
           + " | ".join(f"abs. α={a:g}" for a in ALPHAS) + " |", "|---:|---:|" + "---:|" * 2 * len(ALPHAS)]
    for s in sets:
        cells = [f"{100 * np.mean(s['per_run_std'][f'{f} α={a:g}']):.3f}" for f in ("relative", "absolute")
                 for a in ALPHAS]
        md.append(f"| {s['interval']:g} s | {s['baseline'] / 1000:g} km | " + " | ".join(cells) + " |")
    md += ["", "## α = 0.0005 against 0.15, and the order of the points", "",
           "| interval | baseline | relative | absolute | relative, reversed − as is | absolute, reversed − as is |",
           "|---:|---:|---:|---:|---:|---:|"]
    for s in sets:
        md.append(f"| {s['interval']:g} s | {s['baseline'] / 1000:g} km | "
                  f"{pct(gain(s, 'relative α=0.0005', 'relative α=0.15'))} | "
                  f"{pct(gain(s, 'absolute α=0.0005', 'absolute α=0.15'))} | "
                  f"{pct(gain(s, 'relative α=0.0005 reversed', 'relative α=0.0005'))} | "
                  f"{pct(gain(s, 'absolute α=0.0005 reversed', 'absolute α=0.0005'))} |")
    f = data["findings"][0]
    md += ["", f"**Verdict on '{CLAIM}'** (jaxnav's form): {f['verdict']}.", "", f"Measured: {f['measured']}."]
    return "\n".join(md)


def main(argv=None) -> None:
    args = study_parser(__doc__, "4 turns, 4 runs, 1 s fixes at 0 and 10 km").parse_args(argv)
    out = results_dir(__file__, args.out)
    if args.replot:
        data = json.loads((out / "paper_ukf_alpha.json").read_text())
    else:
        t0 = time.perf_counter()
        data = run(args)
        data["wall_s"] = time.perf_counter() - t0
    data["findings"] = findings(data)
    write_results(out, "paper_ukf_alpha", markdown(data), data)
    if not args.replot:
        record_wall(out, __file__, data["wall_s"], args.quick)
    print(f"wrote {out}/paper_ukf_alpha.md and .json")


if __name__ == "__main__":
    main()
