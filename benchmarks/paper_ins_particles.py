"""The report's particle filters on the INS study: Figures 8-9 and Table 3 (digest §3).

    python benchmarks/paper_ins_particles.py [--runs 20] [--noises ...] [--workers N] [--quick] [--out DIR]

Figure 9: the meander, HG1700 at 50 Hz, RTK fixes over a 1 km baseline (Table 2: 11 mm
horizontal, 21 mm vertical) every 1 s and every 5 s, under each IMU noise law of ``--noises``:
Gaussian (Figure 4's setting), jaxnav's centred APD (eq 36's shape, λ = 2; α = 0.75
accelerometers, 0.25 gyros; zero mean) and eq 36 as printed (``apd-uncentred``, with its mean of
±0.76 σ: the report's law, under which its EKF and UKF degrade; paper_apd_bias.py). Table 3:
uniform IMU noise, 1 s fixes, RTK at the base station.

Filters, all on the same ``--runs`` paired runs (common random numbers: run r's data and
particle keys are the same for every filter and law; only the IMU noise law differs): EKF, UKF;
the report's UPF and AUPF as it describes them, weighted by the likelihood alone
(``upf(weight='likelihood')``, ``aupf(weight='likelihood')``: UPF-lik, AUPF-lik), N = 200 at 1 s
and, at 5 s, 200/400/600 under eq 36's law (the claim's setting; the first count under the
others, to keep the study near an hour); the attitude-split RBUPF (the particle filter that keeps
its weights on the INS, benchmarks/particles_ins_weights.py); and UKF-bias, the UKF with its
gyro-bias prior widened by eq 36's mean gyro noise (0.76 · ARW/√dt, about 40 °/h on the HG1700),
which tells a particle filter's edge from the compensation of an unmodelled constant bias (the
full-state particle filters random-walk their sensor errors, ``S.drifting_model``).
``--upf`` adds van der Merwe's importance-weighted UPF (its weights collapse here,
particles_ins_weights.py). The Markdown also gives the skewness of the IMU noise summed over an
interval, the noise the filters see between fixes.

The score is the report's: the position predicted just before each fix (free-inertial over
the gap) against the truth; the std of its 3-D error over the curved and over the straight
fixes of each run, averaged over runs with the standard error of that average; Table 3's per
axis mean and std over all fixes; filters are compared on paired per-run values. The UKF and
each particle's UKF use α = 0.15, the report's default. By default (``--proposal block``) the
unscented particle filters push their particles' sigma points through combined steps of 1 s
(``upf(block=50)``), 10-33× faster per run; their error stds agree with the per-step proposal's
within the runs' Monte Carlo error (paired differences in the Markdown against the kept
``paper_ins_particles_steps.json``; benchmarks/upf_block_gaps.py). ``--proposal steps`` pushes 43
sigma points per particle through every IMU step, as the report ran them (3-18 minutes per run
each on one core). Writes DIR/paper_ins_particles.md and .json (after every case, so a stopped
run keeps what it measured; with the ``findings`` rows of benchmarks/results/FINDINGS.md) and
per case a PNG of run 1's pre-update error against time.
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
from _ins_particles_report import ALPHA, AXES, findings, interval_skewness, predicted, report  # noqa: E402
from jaxnav.core.interval import blocks_of  # noqa: E402
from jaxnav.core.sigma_points import ScaledSigmaPoints  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.experiments import metrics  # noqa: E402
from jaxnav.core.montecarlo import run_keys, worker_pool  # noqa: E402
from jaxnav.nav.imu import APD  # noqa: E402
from jaxnav.nav.ins_mixed_model import ins_mixed_model  # noqa: E402

TABLE3 = {"UKF": {"north": (0.1, 1.9), "east": (-0.02, 2.0), "down": (0.6, 2.0)},  # report: mean, std [cm]
          "UPF": {"north": (0.1, 1.7), "east": (-0.1, 1.9), "down": (0.5, 2.0)}}


@dataclass(frozen=True)
class Case:
    noise: str
    interval: float
    baseline: float
    particles: tuple = ()  # (kind, N) of each particle filter
    gaussian: tuple = ("EKF", "UKF", "UKF-bias")


def cases(noises: list, kinds: list, counts: dict) -> dict:
    """The cases of ``kinds`` ('fig9_1s', 'fig9_5s', 'table3'): Figure 9's under each law of
    ``noises``. ``counts``: {filter kind: particle counts}; at 1 s and in Table 3 each kind runs
    its first count, at 5 s every count under eq 36's law and the first under the others."""
    def pf(every: bool) -> tuple:
        return tuple((k, n) for k, ns in counts.items() for n in (ns if every else ns[:1]))
    out = {}
    for kind in kinds:
        if kind == "table3":
            out[kind] = Case("uniform", 1.0, 0.0, tuple(p for p in pf(False) if p[0] != "AUPF-lik"), ("EKF", "UKF"))
            continue
        iv = float(kind[5])
        for noise in noises:
            ps = pf(iv == 5.0 and noise == "apd-uncentred")
            out[f"{kind}_{noise}"] = Case(noise, iv, 1000.0, ps if iv == 5.0 else tuple(p for p in ps
                                                                                      if p[0] != "AUPF-lik"))
    return out


def gyro_bias_var(setup: S.Setup) -> float:
    """(eq 36's mean gyro noise)² [rad²/s²]: mean/σ of the α = 0.25 law times the per-step σ ARW/√dt."""
    mean, var, _ = APD(0.25, 2.0, centred=False).moments()
    return (mean / var**0.5 * setup.grade.arw) ** 2 / setup.imu.dt[0]


@dataclass(frozen=True)
class _Run:
    """One run of one filter (``kind``: 'EKF', 'UKF', 'UKF-bias', 'RBUPF', 'UPF', 'UPF-lik', 'AUPF-lik'; ``n``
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
        if self.kind == "UKF-bias":  # the gyro-bias prior widened to cover eq 36's mean gyro noise
            b = setup.model.tangent_fields["b_g"]
            prior = jn.Gaussian(prior.mean, prior.cov.at[b, b].add(gyro_bias_var(setup) * jnp.eye(3)))
        if self.kind in S.FILTERS or self.kind == "UKF-bias":
            r = S.run_filter(setup, S.FILTERS[self.kind[:3]](ALPHA), prior, ys, us)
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
        weight = "likelihood" if self.kind.endswith("-lik") else "importance"
        if self.kind.startswith("AUPF"):
            # Q adapts from the shadow's innovations; the interval's own noise is its floor.
            cm = jn.CovarianceMatching(window=10, q_floor=jnp.diagonal(inputs.Q[0]))
            r = jn.aupf(ium, prior, yb, adaptive=cm, block=self.block, weight=weight, **common)
        else:
            r = jn.upf(ium, prior, yb, weight=weight, block=self.block, **common)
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


def run_case(case: Case, runs: int, workers: int, pool, quick: bool, proposal: str = "steps") -> tuple[dict, tuple]:
    cfg = S.StudyConfig(noise=case.noise, interval=case.interval, baseline=case.baseline, alpha=ALPHA,
                        scenario_kwargs={"turns": 4} if quick else {})
    setup = S.prepare(cfg)
    block = proposal_block(setup, proposal)
    # Common random numbers: run r's data key and particle key are the same for every filter.
    keys = particle_keys(jax.random.key_data(jnp.stack([jax.random.key(100 + r) for r in range(runs)])))
    plan = [(_Run(k), runs, min(runs, 10)) for k in case.gaussian]
    plan += [(_Run(k, n, False if k == "RBUPF" else block), runs, 1) for k, n in case.particles]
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
    ap.add_argument("--runs", type=int, default=20, help="paired runs of every filter (default 20)")
    ap.add_argument("--upf-likelihood", type=int, nargs="*", default=[200, 400, 600],
                    help="the report's likelihood-weighted UPF, particle counts (default 200 400 600)")
    ap.add_argument("--aupf-likelihood", type=int, nargs="*", default=[200],
                    help="the report's likelihood-weighted AUPF at 5 s, particle counts (default 200)")
    ap.add_argument("--rbupf", type=int, nargs="*", default=[20], help="attitude-split RBUPF particle counts (default 20)")
    ap.add_argument("--upf", type=int, nargs="*", default=[],
                    help="van der Merwe's importance-weighted UPF, particle counts (default none)")
    ap.add_argument("--noises", nargs="+", default=["gaussian", "apd", "apd-uncentred"],
                    choices=["gaussian", "apd", "apd-uncentred"], help="Figure 9's IMU noise laws (default all three)")
    ap.add_argument("--cases", nargs="+", default=["fig9_1s", "fig9_5s", "table3"],
                    choices=["fig9_1s", "fig9_5s", "table3"])
    ap.add_argument("--proposal", choices=("steps", "block"), default="block",
                    help="the UPFs' and AUPF's sigma points through combined steps of 1 s (default) or through "
                         "every IMU step (the report's; a few minutes per run)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default 2; 1 with --quick)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke test: 4 turns, 2 runs, 20 particles (10 for the RBUPF), eq 36's law at 5 s only")
    ap.add_argument("--out", default=None, help="results folder (default benchmarks/results/paper_ins_particles)")
    ap.add_argument("--replot", action="store_true", help="rewrite the Markdown and findings from the JSON, no runs")
    a = ap.parse_args(argv)
    if a.replot:
        folder = results_dir(__file__, a.out)
        data = json.loads((folder / "paper_ins_particles.json").read_text())
        data["findings"] = findings(data["results"], data)
        return write_results(folder, "paper_ins_particles", report(data, folder), data)
    if a.quick:
        a.runs, a.upf_likelihood, a.aupf_likelihood, a.rbupf, a.upf = 2, [20], [20], [10], a.upf[:1] and [20]
        a.noises = ["apd-uncentred"] if a.noises == ap.get_default("noises") else a.noises
        a.cases = ["fig9_5s"] if a.cases == ap.get_default("cases") else a.cases
    a.workers = a.workers or (1 if a.quick else 2)
    folder = results_dir(__file__, a.out)
    t0 = time.perf_counter()
    counts = {"UPF-lik": a.upf_likelihood, "AUPF-lik": a.aupf_likelihood, "RBUPF": a.rbupf, "UPF": a.upf}
    all_cases = cases(a.noises, a.cases, {k: tuple(v) for k, v in counts.items() if v})
    data = {"runs": a.runs, "noises": a.noises, "quick": a.quick, "workers": a.workers, "alpha": ALPHA,
            "proposal": a.proposal, "cases": {c: v.__dict__ for c, v in all_cases.items()}, "results": {},
            "skewness": interval_skewness()}
    pool = worker_pool(a.workers) if a.workers > 1 else None
    try:
        for name, c in all_cases.items():
            t = time.perf_counter()
            data["results"][name], (t_fix, curved, first) = run_case(c, a.runs, a.workers, pool, a.quick, a.proposal)
            plot(folder / f"{name}.png", f"{name}: {c.noise} IMU noise, fixes every {c.interval:g} s (run 1)",
                 t_fix, curved, first)
            print(f"{name}: {time.perf_counter() - t:.0f} s", file=sys.stderr, flush=True)
            data["wall_s"] = time.perf_counter() - t0
            data["findings"] = findings(data["results"], data)
            text = report(data, folder)
            write_results(folder, "paper_ins_particles", text, data)  # after every case: a stopped run keeps it
    finally:
        if pool is not None:
            pool.shutdown()
    record_wall(folder, __file__, data["wall_s"], a.quick)
    print(text)
    print(f"wall time {data['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
