"""The report's particle-filter results on the INS study (digest §3: Figures 8-9, Table 3).

    python benchmarks/paper_ins_particles.py [--runs 3] [--particles 20 60] [--upf N ...] [--aupf N ...] [--out DIR]

The simulated meander (885 s, HG1700 at 50 Hz, RTK fixes): with asymmetric APD IMU noise
(report: α = 0.75 accelerometers, 0.25 gyros, λ = 2) at 1 s and 5 s between fixes (Figures 8
and 9), and with uniform noise at 1 s (Table 3). Filters: EKF, UKF, and the Rao-Blackwellized
particle filters on the 21-state INS with only the attitude sampled
(:mod:`jaxnav.nav.ins_mixed_model`): RBPF(N) and RBUPF(N) for each ``--particles`` N; with
``--upf N ...`` also the plain UPF(N) for each N on the interval model (slow, and its weights collapse:
ESS 1 at every fix), and with ``--upf-local N ...`` the UPF with the local proposal
(``covariance='transition'``: each particle's UKF step from the particle itself), and with
``--aupf N ...`` the adaptive UPF (:func:`jaxnav.aupf`: Q by covariance matching over 10 fixes,
floored at the interval's own noise). Score, as the study's: the position predicted just before each fix
(free-inertial over the gap) against the truth, 3-D error mean over curved and straight fix
epochs, and each NED component's mean and std over all fixes, averaged over --runs runs
(common random numbers: run r uses the same data in every filter). A particle filter's
prediction is its filtered mean carried through the next interval's IMU steps. Prints the
tables and times; writes DIR/paper_ins_particles.json and .md, and per case a PNG of the first
run's pre-update 3-D error against time for every filter (the report's Figures 8 and 9).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import pyplot, write_results  # noqa: E402
from jaxnav.core.interval import blocks_of  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments.montecarlo import run_keys  # noqa: E402
from jaxnav.nav import imu as I  # noqa: E402
from jaxnav.nav.ins_mixed_model import ins_mixed_model  # noqa: E402

CASES = {"fig8_apd_1s": ("apd", 1.0), "fig9_apd_5s": ("apd", 5.0), "table3_uniform_1s": ("uniform", 1.0)}
FINDINGS = ["Asymmetric noise: EKF and UKF degrade; the UKF is no longer consistently better than the EKF.",
            "The UPF is consistently best; more particles (200/400/600) help little.",
            "Table 3 (uniform, 1 s, cm, mean/std): UKF lat 0.1/1.9, lon -0.02/2.0, h 0.6/2.0; "
            "UPF lat 0.1/1.7, lon -0.1/1.9, h 0.5/2.0."]


def _scores(ned, curved):
    d = np.linalg.norm(ned, axis=1)
    return {"curved": float(d[curved].mean()) if curved.any() else float("nan"), "straight": float(d[~curved].mean()),
            "ned_mean": ned.mean(0).tolist(), "ned_std": ned.std(0).tolist()}


def _predicted(model, prior_mean, mean, ub):
    """Each fix's prediction: the previous filtered mean (the prior's first) carried through the interval."""
    return jax.vmap(model.transition)(jnp.concatenate([prior_mean[None], mean[:-1]]), ub)


@dataclass(frozen=True)
class _Run:
    """One run of one filter (``kind``: 'EKF', 'UKF', 'RBPF', 'RBUPF', 'UPF', 'UPF-local', 'AUPF'; ``n``
    particles) for the shared Monte Carlo runner: the pre-update NED errors (J, 3) [m] and the
    mean ESS. The run's key holds two raw keys: the data's, then the particle filter's."""

    kind: str
    n: int = 0

    def __call__(self, key, setup, mm, drifting):
        data_key, pf_key = (jax.random.wrap_key_data(k) for k in (key[:2], key[2:]))
        prior, ys, us, _ = S.simulate_run(data_key, setup)
        K = setup.K
        yb, ub, mb = ys[K - 1::K], blocks_of(K, us), setup.step_mask[K - 1::K]
        if self.kind in S.FILTERS:
            r = S.run_filter(setup, S.FILTERS[self.kind](), prior, ys, us)
            return {"ned": S.ned_errors(setup, r.pred_mean, setup.fix_index), "ess": jnp.zeros(())}
        if self.kind.startswith("RB"):
            im, tr = jn.interval(mm), setup.truth
            truth = jax.vmap(lambda k: mm.dynamics.local(tr.lat[k], tr.lon[k], tr.h[k]))(setup.fix_index)
            pr = mm.from_ins(prior)
            r = (jn.rbpf if self.kind == "RBPF" else jn.rbupf)(im, pr, yb, key=pf_key, num_particles=self.n, us=ub, mask=mb)
            return {"ned": mm.position(_predicted(im, pr.mean, r.mean, ub)) - truth, "ess": jnp.mean(r.ess)}
        ekf = S.run_filter(setup, S.FILTERS["EKF"](), prior, ys, us)
        inputs = jn.interval_noise(drifting, jnp.concatenate([prior.mean[None], ekf.mean[:-1]]), ub)
        ium = jn.interval(drifting)
        if self.kind == "AUPF":
            # Q adapts from the shadow's innovations; the interval's own noise is its floor (the
            # UPF's weights need a transition density in every direction).
            cm = jn.CovarianceMatching(window=10, q_floor=jnp.diagonal(inputs.Q[0]))
            r = jn.aupf(ium, prior, yb, key=pf_key, num_particles=self.n, adaptive=cm, us=inputs, mask=mb)
        else:
            r = jn.upf(ium, prior, yb, key=pf_key, num_particles=self.n, us=inputs, mask=mb,
                       covariance="particle" if self.kind == "UPF" else "transition")
        return {"ned": S.ned_errors(setup, _predicted(ium, prior.mean, r.mean, inputs), setup.fix_index),
                "ess": jnp.mean(r.ess)}


def run_case(noise, interval, runs, counts, upf_counts, local_counts=(), aupf_counts=()):
    cfg = S.StudyConfig(noise=noise, interval=interval)
    setup = S.prepare(cfg)
    grade, tr = I.GRADES[cfg.grade], setup.truth
    mm = ins_mixed_model((tr.lat[0], tr.lon[0], tr.h[0]), grade.vrw, grade.arw, setup.sigma, dt=float(setup.imu.dt[0]))
    curved = np.asarray(setup.curved, bool)
    t_fix = np.asarray(setup.fix_index) * float(setup.imu.dt[0])
    # Common random numbers: run r's data key and particle key are the same for every filter.
    keys = np.concatenate([jax.random.key_data(jnp.stack([jax.random.key(s + r) for r in range(runs)]))
                           for s in (100, 7)], axis=1)
    runs_of = [_Run(name) for name in cfg.filters] + [_Run(k, n) for n in counts for k in ("RBPF", "RBUPF")] + \
        [_Run("UPF", n) for n in upf_counts] + [_Run("UPF-local", n) for n in local_counts] + \
        [_Run("AUPF", n) for n in aupf_counts]
    out, first = {}, {}
    for run in runs_of:
        name = run.kind if not run.n else f"{run.kind}({run.n})"
        res, timing = run_keys(run, (setup, mm, S.drifting_model(setup)), keys, chunk=1, progress=False)
        rows = [_scores(ned, curved) for ned in res["ned"]]
        first[name] = np.linalg.norm(res["ned"][0], axis=1)
        agg = lambda key: float(np.mean([row[key] for row in rows]))  # noqa: E731
        out[name] = {"curved_cm": 100 * agg("curved"), "straight_cm": 100 * agg("straight"),
                     "ned_mean_cm": (100 * np.mean([row["ned_mean"] for row in rows], 0)).tolist(),
                     "ned_std_cm": (100 * np.mean([row["ned_std"] for row in rows], 0)).tolist()}
        if run.n:
            out[name]["seconds_per_run"] = timing.run_s / runs
            out[name]["mean_ess"] = float(np.mean(res["ess"]))
        print(f"  {noise} {interval:g} s, {name}: {out[name]['curved_cm']:.2f} / "
              f"{out[name]['straight_cm']:.2f} cm (compile {timing.compile_s:.0f} s)", flush=True)
    return out, (t_fix, curved, first)


def plot(path: Path, title: str, t, curved, errors: dict) -> None:
    """One panel per filter (shared axes, so the filters compare without hiding each other),
    curved sections shaded."""
    plt = pyplot()
    fig, axes = plt.subplots(len(errors), 1, figsize=(10, 1.3 + 1.1 * len(errors)), sharex=True, sharey=True,
                             squeeze=False, layout="constrained")
    top = max(100 * float(np.max(e)) for e in errors.values())
    for i, (ax, (name, e)) in enumerate(zip(axes[:, 0], errors.items())):
        ax.fill_between(t, 0, top, where=curved, color="0.9", step="mid", label="curved section" if i == 0 else None)
        ax.plot(t, 100 * e, lw=0.7, color=f"C{i}", label=name)
        ax.set_ylim(0, top)
        ax.set_ylabel("[cm]")
        ax.legend(loc="upper right", fontsize=7)
    axes[0, 0].set_title(f"{title}: pre-update 3-D position error")
    axes[-1, 0].set_xlabel("time [s]")
    fig.savefig(path)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--particles", type=int, nargs="*", default=[20, 60], help="RBPF/RBUPF particle counts (none: skip them)")
    ap.add_argument("--upf", type=int, nargs="*", default=[], help="also the plain UPF with each of these particle counts (slow)")
    ap.add_argument("--upf-local", type=int, nargs="*", default=[],
                    help="also the UPF with the local proposal (covariance='transition') with each of these counts")
    ap.add_argument("--aupf", type=int, nargs="*", default=[],
                    help="also the adaptive UPF (covariance matching on Q, window 10 fixes) with each of these counts")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/paper_ins_particles"))
    a = ap.parse_args(argv)
    results = {}
    a.out.mkdir(parents=True, exist_ok=True)
    for case in a.cases:
        noise, interval = CASES[case]
        t = time.perf_counter()
        results[case], (t_fix, curved, first) = run_case(noise, interval, a.runs, a.particles, a.upf, a.upf_local, a.aupf)
        plot(a.out / f"{case}.png", f"{case}: {noise} IMU noise, fixes every {interval:g} s (run 1)", t_fix, curved, first)
        print(f"{case}: {time.perf_counter() - t:.0f} s", flush=True)
    lines = ["# The report's INS particle-filter results, jaxnav", "", "Report's findings:", ""]
    lines += [f"- {f}" for f in FINDINGS]
    for case, res in results.items():
        lines += ["", f"## {case} ({a.runs} runs): pre-update position error [cm]", "",
                  "| filter | curved 3-D mean | straight 3-D mean | N / E / D mean | N / E / D std | mean ESS | s per run |",
                  "|---|---|---|---|---|---|---|"]
        for name, s in res.items():
            ned_m = " / ".join(f"{v:.2f}" for v in s["ned_mean_cm"])
            ned_s = " / ".join(f"{v:.2f}" for v in s["ned_std_cm"])
            extra = f"{s['mean_ess']:.1f} | {s['seconds_per_run']:.0f}" if "mean_ess" in s else "— | —"
            lines.append(f"| {name} | {s['curved_cm']:.2f} | {s['straight_cm']:.2f} | {ned_m} | {ned_s} | {extra} |")
    text = "\n".join(lines) + "\n"
    print(text)
    write_results(a.out, "paper_ins_particles", text)
    write_results(a.out, "paper_ins_particles", data={"runs": a.runs, "results": results})


if __name__ == "__main__":
    main()
