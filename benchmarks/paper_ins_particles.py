"""The report's particle filters on the INS study: Figure 9 and Table 3 (digest §3).

    python benchmarks/paper_ins_particles.py [--runs 20] [--pf-runs 4] [--workers N] [--quick] [--out DIR]

Figure 9: the meander, HG1700 at 50 Hz, asymmetric IMU noise (eq 36, λ = 2; α = 0.75
accelerometers, 0.25 gyros), RTK fixes over a 1 km baseline (Table 2: 11 mm horizontal, 21 mm
vertical), every 1 s (EKF, UKF, UPF(200)) and every 5 s (EKF, UKF, UPF(200/400/600), AUPF(200)).
Table 3: uniform IMU noise, 1 s fixes, RTK at the base station. The noise law of Figure 9 is
eq 36 as printed, with its non-zero mean (``--noise apd`` for jaxnav's centred law): under it
the report's EKF and UKF degrade, and under centred noise they do not (paper_apd_bias.py).

The score is the report's: the position predicted just before each fix (free-inertial over
the gap) against the truth; the std of its 3-D error over the curved and over the straight
fixes of each run, averaged over runs with the standard error of that average; Table 3's per
axis mean and std over all fixes. Every filter sees the same data in run r (common random
numbers), so filters are compared on paired per-run values. The UKF and each particle's UKF use
α = 0.15, the report's default. Filters besides the report's, as controlled experiments:
RBUPF(N) (only the attitude sampled, :mod:`jaxnav.nav.ins_mixed_model`) and UPF-lik(N), the
report's weighting (p(y|x) alone, ``weight='likelihood'``; not an importance weight) at 5 s.

The unscented particle filters run on the first ``--pf-runs`` runs (paired with the same runs
of the Gaussian filters); the other filters on all ``--runs``. By default (``--proposal
block``) the UPFs push their particles' sigma points through combined steps of 1 s
(``upf(block=50)``), the AUPF's likewise, 10-33× faster per run; their error stds agree with
the per-step proposal's within the runs' Monte Carlo error (the paired differences are in the
Markdown; within 1 % at 1-30 s in Figure 5's settings, benchmarks/upf_block_gaps.py).
``--proposal steps`` pushes 43 sigma points per particle through every IMU step, as the report
ran them (3-18 minutes per run each on one core). Where
the folder holds a per-step run as ``paper_ins_particles_steps.json``, the Markdown adds each
particle filter's paired per-run difference from it (the same data and particle keys). Writes
DIR/paper_ins_particles.md and .json (with the ``findings`` rows of
benchmarks/results/FINDINGS.md) and per case a PNG of run 1's pre-update error against time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import pyplot, record_wall, results_dir, write_results  # noqa: E402
from _ins_particles_report import ALPHA, AXES, findings, predicted, report  # noqa: E402
from jaxnav.core.interval import blocks_of  # noqa: E402
from jaxnav.core.sigma_points import ScaledSigmaPoints  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402
from jaxnav.core.montecarlo import run_keys, worker_pool  # noqa: E402
from jaxnav.nav.ins_mixed_model import ins_mixed_model  # noqa: E402

TABLE3 = {"UKF": {"north": (0.1, 1.9), "east": (-0.02, 2.0), "down": (0.6, 2.0)},  # report: mean, std [cm]
          "UPF": {"north": (0.1, 1.7), "east": (-0.1, 1.9), "down": (0.5, 2.0)}}


@dataclass(frozen=True)
class Case:
    noise: str
    interval: float
    baseline: float
    upf: tuple  # particle counts of the plain UPF
    aupf: tuple = ()
    likelihood: tuple = ()  # particle counts of the likelihood-weighted UPF


def cases(noise: str, upf5: tuple, aupf: tuple, upf1: tuple, lik: tuple) -> dict:
    return {"fig9_1s": Case(noise, 1.0, 1000.0, upf1), "fig9_5s": Case(noise, 5.0, 1000.0, upf5, aupf, lik),
            "table3": Case("uniform", 1.0, 0.0, upf1)}


@dataclass(frozen=True)
class _Run:
    """One run of one filter (``kind``: 'EKF', 'UKF', 'RBUPF', 'UPF', 'UPF-lik', 'AUPF'; ``n``
    particles; ``block``: the unscented particle filters' proposal, as for :func:`jaxnav.upf`)
    for the shared Monte Carlo runner: the pre-update NED errors (J, 3) [m] and the mean ESS.
    The run's key holds two raw keys: the data's, then the particle filter's."""

    kind: str
    n: int = 0
    block: bool | int = False

    @property
    def name(self) -> str:
        return f"{self.kind}({self.n})" if self.n else self.kind  # the proposal is recorded beside

    def __call__(self, key, setup, mm, drifting):
        data_key, pf_key = (jax.random.wrap_key_data(k) for k in (key[:2], key[2:]))
        prior, ys, us, _ = S.simulate_run(data_key, setup)
        K = setup.K
        yb, ub, mb = ys[K - 1::K], blocks_of(K, us), setup.step_mask[K - 1::K]
        rule = ScaledSigmaPoints(alpha=ALPHA)
        if self.kind in S.FILTERS:
            r = S.run_filter(setup, S.FILTERS[self.kind](ALPHA), prior, ys, us)
            return {"ned": S.ned_errors(setup, r.pred_mean, setup.fix_index), "ess": jnp.zeros(())}
        if self.kind == "RBUPF":
            im, tr = jn.interval(mm), setup.truth
            truth = jax.vmap(lambda k: mm.dynamics.local(tr.lat[k], tr.lon[k], tr.h[k]))(setup.fix_index)
            pr = mm.from_ins(prior)
            r = jn.rbupf(im, pr, yb, key=pf_key, num_particles=self.n, us=ub, mask=mb, sigma_points=rule)
            return {"ned": mm.position(predicted(im, pr.mean, r.mean, ub)) - truth, "ess": jnp.mean(r.ess)}
        # The full-state particle filters need a transition density in every direction: the
        # sensor errors random-walk slowly (S.drifting_model), and the interval's noise is that
        # of the EKF's path through it.
        ekf = S.run_filter(setup, S.FILTERS["EKF"](), prior, ys, us)
        inputs = jn.interval_noise(drifting, jnp.concatenate([prior.mean[None], ekf.mean[:-1]]), ub)
        ium = jn.interval(drifting)
        common = dict(key=pf_key, num_particles=self.n, us=inputs, mask=mb, sigma_points=rule)
        if self.kind == "AUPF":
            # Q adapts from the shadow's innovations; the interval's own noise is its floor.
            cm = jn.CovarianceMatching(window=10, q_floor=jnp.diagonal(inputs.Q[0]))
            r = jn.aupf(ium, prior, yb, adaptive=cm, block=self.block, **common)
        else:
            r = jn.upf(ium, prior, yb, weight="likelihood" if self.kind == "UPF-lik" else "importance",
                       block=self.block, **common)
        return {"ned": S.ned_errors(setup, predicted(ium, prior.mean, r.mean, inputs), setup.fix_index),
                "ess": jnp.mean(r.ess)}


def stats(ned: np.ndarray, curved: np.ndarray) -> dict:
    """Scores of (R, J, 3) pre-update NED errors [m], as :func:`jaxnav.experiments.ins_study.run`
    gives them: the 3-D error's mean and std over curved and over straight fixes and each axis's
    over all fixes (run averages ± s.e.), and the per-run stds for paired comparisons."""
    d = np.linalg.norm(ned, axis=-1)
    return {"runs": int(ned.shape[0]), "curved": metrics.summary(d[:, curved]), "straight": metrics.summary(d[:, ~curved]),
            "ned": {ax: metrics.summary(ned[:, :, i]) for i, ax in enumerate(AXES)},
            "per_run_std": {"curved": d[:, curved].std(axis=1, ddof=1).tolist(),
                            "straight": d[:, ~curved].std(axis=1, ddof=1).tolist(),
                            **{ax: ned[:, :, i].std(axis=1, ddof=1).tolist() for i, ax in enumerate(AXES)}}}


def run_plan(setup: S.Setup, plan: list, keys: np.ndarray, workers: int, pool, label: str = "") -> tuple[dict, dict]:
    """Run each (``_Run``, runs, chunk) of ``plan`` on the first ``runs`` of ``keys`` (R, 4): the
    data's raw key, then the particle filter's. Returns {name: :func:`stats` with timings} and
    {name: run 1's pre-update 3-D errors (J,)}."""
    grade, tr = setup.grade, setup.truth
    mm = ins_mixed_model((tr.lat[0], tr.lon[0], tr.h[0]), grade.vrw, grade.arw, setup.sigma, dt=float(setup.imu.dt[0]))
    curved = np.asarray(setup.curved, bool)
    out, first = {}, {}
    for run, r, chunk in plan:
        res, timing = run_keys(run, (setup, mm, S.drifting_model(setup)), keys[:r], chunk=chunk, progress=False,
                               workers=workers, pool=pool)
        first[run.name] = np.linalg.norm(res["ned"][0], axis=1)
        s = out[run.name] = {**stats(res["ned"], curved), "compile_s": timing.compile_s,
                             "seconds_per_run": timing.run_s * min(workers, r) / r}
        if run.n:
            s["mean_ess"] = float(np.mean(res["ess"]))
        print(f"  {label}{run.name} ({r} runs): std curved {100 * s['curved']['std']:.2f}, straight "
              f"{100 * s['straight']['std']:.2f} cm; compile {timing.compile_s:.0f} s, {s['seconds_per_run']:.0f} s "
              "per run", file=sys.stderr, flush=True)
    return out, first


def proposal_block(setup: S.Setup, proposal: str, seconds: float = 1.0) -> int | bool:
    """The unscented particle filters' ``block`` for ``proposal``: 'steps', sigma points through
    every IMU step (False); 'block', through combined steps of ``seconds`` (their IMU steps; see
    benchmarks/upf_block_gaps.py)."""
    return round(seconds / float(setup.imu.dt[0])) if proposal == "block" else False


def particle_keys(data_keys: np.ndarray, seed: int = 7) -> np.ndarray:
    """(R, 4): each run's raw data key (R, 2) beside a particle-filter key of its own."""
    pf = jax.random.key_data(jnp.stack([jax.random.key(seed + r) for r in range(len(data_keys))]))
    return np.concatenate([np.asarray(data_keys), np.asarray(pf)], axis=1)


def run_case(case: Case, runs: int, pf_runs: int, rbupf: tuple, workers: int, pool,
             quick: bool, proposal: str = "steps") -> tuple[dict, tuple]:
    cfg = S.StudyConfig(noise=case.noise, interval=case.interval, baseline=case.baseline, alpha=ALPHA,
                        scenario_kwargs={"turns": 4} if quick else {})
    setup = S.prepare(cfg)
    block = proposal_block(setup, proposal)
    # Common random numbers: run r's data key and particle key are the same for every filter.
    keys = particle_keys(jax.random.key_data(jnp.stack([jax.random.key(100 + r) for r in range(runs)])))
    plan = [(_Run(k), runs, min(runs, 10)) for k in ("EKF", "UKF")] + [(_Run("RBUPF", n), runs, 1) for n in rbupf]
    plan += [(_Run(kind, n, block), pf_runs, 1) for kind, counts in (("UPF", case.upf), ("UPF-lik", case.likelihood))
             for n in counts] + [(_Run("AUPF", n, block), pf_runs, 1) for n in case.aupf]
    out, first = run_plan(setup, plan, keys, workers, pool, f"{case.noise} {case.interval:g} s, ")
    return out, (np.asarray(setup.fix_index) * float(setup.imu.dt[0]), np.asarray(setup.curved, bool), first)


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
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=20, help="paired runs of the EKF, UKF and RBUPF (default 20)")
    ap.add_argument("--pf-runs", type=int, default=4, help="of those, the runs of the unscented particle filters (default 4)")
    ap.add_argument("--upf", type=int, nargs="*", default=[200, 400, 600],
                    help="UPF particle counts at 5 s (default 200 400 600)")
    ap.add_argument("--upf-1s", type=int, nargs="*", default=[200],
                    help="UPF particle counts at 1 s and in Table 3 (default 200)")
    ap.add_argument("--aupf", type=int, nargs="*", default=[200], help="AUPF particle counts at 5 s (default 200)")
    ap.add_argument("--upf-likelihood", type=int, nargs="*", default=[200],
                    help="the report's likelihood-weighted UPF, particle counts at 5 s (default 200)")
    ap.add_argument("--rbupf", type=int, nargs="*", default=[20], help="RBUPF particle counts (default 20)")
    ap.add_argument("--noise", default="apd-uncentred", choices=["apd", "apd-uncentred"],
                    help="Figure 9's asymmetric law (default: eq 36 as printed, with its mean)")
    ap.add_argument("--cases", nargs="+", default=["fig9_1s", "fig9_5s", "table3"],
                    choices=["fig9_1s", "fig9_5s", "table3"])
    ap.add_argument("--proposal", choices=("steps", "block"), default="block",
                    help="the UPFs' and AUPF's sigma points through combined steps of 1 s (default) or through "
                         "every IMU step (the report's; a few minutes per run)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default 2; 1 with --quick)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke test: 4 turns, 3 runs (2 for the particle filters), 20 particles, 5 s only")
    ap.add_argument("--out", default=None, help="results folder (default benchmarks/results/paper_ins_particles)")
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown and findings from the JSON, no runs")
    a = ap.parse_args(argv)
    if a.replot:
        folder = results_dir(__file__, a.out)
        data = json.loads((folder / "paper_ins_particles.json").read_text())
        data["findings"] = findings(data["results"], data)
        return write_results(folder, "paper_ins_particles", report(data, folder), data)
    if a.quick:
        a.runs, a.pf_runs, a.upf, a.upf_1s, a.aupf, a.upf_likelihood, a.rbupf = 3, 2, [20], [20], [20], [20], [10]
        a.cases = ["fig9_5s"] if a.cases == ap.get_default("cases") else a.cases
    a.workers = a.workers or (1 if a.quick else 2)
    a.pf_runs = min(a.pf_runs, a.runs)
    folder = results_dir(__file__, a.out)
    t0 = time.perf_counter()
    all_cases = cases(a.noise, tuple(a.upf), tuple(a.aupf), tuple(a.upf_1s), tuple(a.upf_likelihood))
    data = {"runs": a.runs, "pf_runs": a.pf_runs, "noise": a.noise, "quick": a.quick, "workers": a.workers,
            "alpha": ALPHA, "proposal": a.proposal, "cases": {c: all_cases[c].__dict__ for c in a.cases}, "results": {}}
    pool = worker_pool(a.workers) if a.workers > 1 else None
    try:
        for case in a.cases:
            t = time.perf_counter()
            data["results"][case], (t_fix, curved, first) = run_case(
                all_cases[case], a.runs, a.pf_runs, tuple(a.rbupf), a.workers, pool, a.quick, a.proposal)
            c = all_cases[case]
            plot(folder / f"{case}.png", f"{case}: {c.noise} IMU noise, fixes every {c.interval:g} s (run 1)",
                 t_fix, curved, first)
            print(f"{case}: {time.perf_counter() - t:.0f} s", file=sys.stderr, flush=True)
    finally:
        if pool is not None:
            pool.shutdown()
    data["wall_s"] = time.perf_counter() - t0
    data["findings"] = findings(data["results"], data)
    text = report(data, folder)
    write_results(folder, "paper_ins_particles", text, data)
    record_wall(folder, __file__, data["wall_s"], a.quick)
    print(text)
    print(f"wall time {data['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
