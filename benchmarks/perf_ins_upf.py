"""UPF on the 21-state INS model: time and memory against real time (issues 5 and 24).

    python benchmarks/perf_ins_upf.py [--particles 1000] [--turns 18] [--proposals steps block rbupf]

The meander (``--turns 18`` is the full 885 s survey; fewer turns shorten it) with APD IMU
noise and 1 Hz RTK fixes; the UPF runs on the fix-to-fix interval model, with each interval's
process noise fixed along the EKF's path (``jaxnav.interval_noise``). Three filters, on the
same data and key: ``steps``, 43 sigma points per particle through the 50 IMU steps of each
interval; ``block``, through the interval's combined step (``upf(..., block=True)``, the
weights still exact); ``rbupf``, the Rao-Blackwellized UPF with only the attitude sampled
(``jaxnav.nav.ins_mixed_model``), its split's A's and noise along the EKF's path
(``interval_noise(..., jacobian=True)``) and each particle's K plain steps. Prints compile and
run time separately, the run time over the trajectory's duration (≤ 1 is real time), the peak resident memory, the effective sample size
at the fixes and the post-fix position error beside the EKF's.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import Report, compile_timed, results_dir  # noqa: E402
from jaxnav.experiments import ins_study as S  # noqa: E402
from jaxnav.nav.ins_mixed_model import ins_mixed_model  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--particles", type=int, default=1000)
    ap.add_argument("--turns", type=int, default=18, help="meander turns (18: the full survey)")
    ap.add_argument("--drift-time", type=float, default=3600.0,
                    help="sensor errors drift by their 1σ over this time [s] (the UPF needs a transition density)")
    ap.add_argument("--proposals", nargs="+", default=["steps", "block", "rbupf"], choices=["steps", "block", "rbupf"],
                    help="steps: sigma points through every IMU step of an interval (van der Merwe's UPF as the "
                         "report ran it); block: through the interval's combined step (upf(block=True)); rbupf: the "
                         "Rao-Blackwellized UPF with the attitude sampled, its split along the EKF's path")
    ap.add_argument("--out", default=None, help="output folder (default benchmarks/results/perf_ins_upf/)")
    args = ap.parse_args(argv)
    cfg = S.StudyConfig(noise="apd", scenario_kwargs={"turns": args.turns})
    setup = S.prepare(cfg)
    model = S.drifting_model(setup, args.drift_time)
    setup = dataclasses.replace(setup, model=model)
    prior, ys, us, _ = S.simulate_run(jax.random.PRNGKey(0), setup)
    duration = setup.T * float(setup.imu.dt[0])
    ekf = jn.ekf(model, prior, ys, us=us, mask=setup.step_mask, save_every=setup.K)
    yb, ub, mb = jn.interval_data(setup.K, ys, us, setup.step_mask)
    refs = jnp.concatenate([prior.mean[None], ekf.mean[:-1]])
    t = time.perf_counter()
    inputs = jn.interval_noise(model, refs, ub)
    jax.block_until_ready(inputs.Q)
    t_noise = time.perf_counter() - t
    e_ekf = np.asarray(S.position_errors(setup, ekf.mean, setup.fix_index))
    say = Report()
    say(f"meander {duration:.0f} s, {setup.T} IMU steps, {len(setup.fix_index)} fixes; UPF({args.particles}); "
        f"interval noise {t_noise:.1f} s")
    say(f"post-fix 3-D error, mean over fixes [cm]: EKF {100 * e_ekf.mean():.2f}")
    rows = {}
    g, tr = setup.grade, setup.truth
    mm = ins_mixed_model((tr.lat[0], tr.lon[0], tr.h[0]), g.vrw, g.arw, setup.sigma, dt=float(setup.imu.dt[0]))
    for proposal in args.proposals:
        if proposal == "rbupf":  # the split's A's and noise along the EKF's path, each particle its own steps
            shared = jn.interval_noise(mm, jax.vmap(mm.state_from_ins)(refs), ub,
                                       jacobian=True)
            run = jax.jit(lambda k, u=shared: jn.rbupf(jn.interval(mm), mm.from_ins(prior), yb, key=k,
                                                       num_particles=args.particles, us=u, mask=mb))
        else:
            run = jax.jit(lambda k, b=proposal == "block": jn.upf(jn.interval(model), prior, yb, key=k,
                                                                  num_particles=args.particles, us=inputs, mask=mb,
                                                                  block=b))
        compiled, t_compile = compile_timed(run, jax.random.PRNGKey(1))
        t = time.perf_counter()
        res = compiled(jax.random.PRNGKey(1))
        jax.block_until_ready(res.mean)
        t_run = time.perf_counter() - t
        if proposal == "rbupf":
            truth = jax.vmap(lambda k: mm.dynamics.local(tr.lat[k], tr.lon[k], tr.h[k]))(setup.fix_index)
            e = np.linalg.norm(np.asarray(mm.position(res.mean) - truth), axis=1)
        else:
            e = np.asarray(S.position_errors(setup, res.mean, setup.fix_index))
        ess = np.asarray(res.ess)
        rows[proposal] = {"compile_s": t_compile, "run_s": t_run, "real_time_ratio": t_run / duration,
                          "ess_median": float(np.median(ess)), "ess_max": float(ess.max()), "error_cm": 100 * e.mean()}
        say(f"{proposal:>5}: compile {t_compile:.1f} s, run {t_run:.1f} s = {t_run / duration:.3f} x real time; "
            f"ESS at fixes median {np.median(ess):.1f}, max {ess.max():.1f}; post-fix error {100 * e.mean():.2f} cm")
    for a, b in (("block", "steps"), ("rbupf", "block")):
        if a in rows and b in rows:
            say(f"{a}/{b} run time: {rows[a]['run_s'] / rows[b]['run_s']:.3f}")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    say(f"peak RSS {rss:.2f} GB")
    say.write(results_dir(__file__, args.out), "perf_ins_upf", f"UPF({args.particles}) on the meander",
              {"args": vars(args), "duration_s": duration, "interval_noise_s": t_noise, "peak_rss_gb": rss,
               "error_cm_ekf": 100 * e_ekf.mean(), "proposals": rows})


if __name__ == "__main__":
    main()
