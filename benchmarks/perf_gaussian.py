"""Speed of jaxnav's UKF and EKF+RTS against filterpy and dynamax on Lorenz-96.

n = 21 states, 3 observed components, T steps, a batch of Monte Carlo runs, float64.
First checks that every implementation produces the same estimates on the same data, then
prints compile time, run time, µs per step per run, achieved GFLOP/s and the speed ratios,
with two floors beside them: the UKF's sigma points through f alone, and f together with the
linear algebra any UKF step needs (two Cholesky factors and one covariance product).

    python benchmarks/perf_gaussian.py                 # full size (64 runs x 5000 steps)
    python benchmarks/perf_gaussian.py --runs 8 --steps 500 --peer-steps 200   # quick

Peers come from the ``bench`` extra (pip install -e '.[bench]'); a missing peer is skipped.
filterpy runs one run at a time (its API is a per-step Python loop), so it is timed on one run
of --filterpy-steps steps; dynamax is vmapped over all runs for --peer-steps steps. µs per step
per run is the common unit. Times are medians of --repeats rounds after compilation, each round
calling every implementation in turn, so that a slow spell of the machine hits all alike.
"""

from __future__ import annotations

import argparse
import os
import time

# One XLA CPU device per core, so the Monte Carlo batch can also be sharded over them (the
# single-device rows keep everything on device 0). Must be set before jax is imported.
os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")

import jax  # noqa: E402
from jax.sharding import Mesh, NamedSharding, PartitionSpec  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import Report, compile_timed, results_dir, timed_alternately  # noqa: E402
from _gaussian_floors import floors  # noqa: E402

N, DT, FORCING = 21, 0.01, 8.0
OBS = np.array([0, 7, 14])
ALPHA, BETA, KAPPA = 1.0, 2.0, 0.0
UKF_KFLOP = 89.5  # nominal flops of one UKF step for this problem (issue #2's figure)


def l96_rhs(z, roll):
    return (roll(z, -1) - roll(z, 2)) * roll(z, 1) - z + FORCING


def l96(x, roll=jnp.roll):
    k1 = l96_rhs(x, roll)
    k2 = l96_rhs(x + 0.5 * DT * k1, roll)
    k3 = l96_rhs(x + 0.5 * DT * k2, roll)
    k4 = l96_rhs(x + DT * k3, roll)
    return x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def l96_np(x, dt=None):
    return np.asarray(l96(x, roll=np.roll))


def observe(x):
    return x[..., OBS]


Q = 1e-2 * np.eye(N)
R = 0.5 * np.eye(3)


def simulate(runs, steps, seed=0):
    rng = np.random.default_rng(seed)
    x = FORCING + rng.normal(size=(runs, N))
    for _ in range(500):  # spin up onto the attractor
        x = np.stack([l96_np(xi) for xi in x])
    ys = np.empty((runs, steps, 3))
    Lq = np.linalg.cholesky(Q)
    for k in range(steps):
        x = np.stack([l96_np(xi) for xi in x]) + rng.normal(size=(runs, N)) @ Lq.T
        ys[:, k] = observe(x) + rng.normal(size=(runs, 3)) * np.sqrt(R[0, 0])
    return ys


# Lorenz-96 is chaotic and only 3 of 21 components are observed, so differences at rounding
# level grow over a long run. dynamax also adds 1e-9 to the innovation covariance's diagonal
# before solving (psd_solve's diagonal_boost), so it starts ~1e-9 away. Agreement is judged
# over the first CHECK_STEPS steps, where such differences are still small.
CHECK_STEPS = 10


def agreement(a, b):
    d = np.abs(np.asarray(a) - np.asarray(b))
    return float(d[:, :CHECK_STEPS].max()), float(d.max())


say = Report()
ROWS: dict = {}


def row(name, compile_s, run_s, steps, runs, flops=None):
    us = run_s / steps / runs * 1e6
    gf = "" if flops is None else f"{flops / run_s / 1e9:8.2f}"
    cs = "" if compile_s is None else f"{compile_s:8.2f}"
    say(f"{name:34s} {cs:>9s} {run_s:9.3f} {us:12.2f} {gf:>9s}")
    ROWS[name] = {"compile_s": compile_s, "run_s": run_s, "us_per_step_run": us, "steps": steps, "runs": runs}
    return us


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--peer-steps", type=int, default=1000, help="steps timed for dynamax")
    ap.add_argument("--filterpy-steps", type=int, default=300, help="steps of one run timed for filterpy")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=None, help="output folder (default benchmarks/results/perf_gaussian/)")
    a = ap.parse_args(argv)
    say(f"Lorenz-96, n={N}, m=3, T={a.steps}, runs={a.runs}, float64, devices={jax.devices()}")
    ys = simulate(a.runs, a.steps)
    model = jn.GaussianSSM(f=l96, h=observe, Q=Q, R=R)
    prior = jn.Gaussian(jnp.full(N, FORCING), 4.0 * jnp.eye(N))
    rule = jn.ScaledSigmaPoints(ALPHA, BETA, KAPPA)

    # Each implementation returns what dynamax is asked for: filtered means and covariances
    # (and jaxnav's log-likelihood); XLA drops the unused outputs of FilterResult.
    def ukf_batch(ys):
        def one(y):
            res = jn.ukf(model, prior, y, sigma_points=rule)
            return res.mean, res.cov, res.log_likelihood

        return jax.vmap(one)(ys)

    def ekf_rts_batch(ys):
        def one(y):
            res = jn.ekf(model, prior, y)
            sm = jn.rts(model, prior, res)
            return res.mean, sm.mean, sm.cov

        return jax.vmap(one)(ys)

    model_floor, kernel_floor, ekf_rts_floor = floors(l96, prior, Q, OBS, ALPHA, KAPPA)

    ys_j = jax.device_put(jnp.asarray(ys), jax.devices()[0])
    impl: dict = {}  # name -> (compiled, args, compile s, steps, runs)

    def add(name, fn, *args, steps=a.steps, runs=a.runs):
        compiled, seconds = compile_timed(fn, *args)
        impl[name] = (compiled, args, seconds, steps, runs)

    add("jaxnav UKF (vmap)", ukf_batch, ys_j)
    devices = jax.devices()
    sharded = len(devices) > 1 and a.runs % len(devices) == 0
    if sharded:
        # The same jitted function on inputs sharded along the run axis: XLA partitions the
        # batch over the devices (each a CPU core here), no code change in the filter.
        ys_sh = jax.device_put(ys_j, NamedSharding(Mesh(np.array(devices), ("runs",)), PartitionSpec("runs")))
        add(f"jaxnav UKF (sharded, {len(devices)} devices)", ukf_batch, ys_sh)
    add("jaxnav EKF+RTS (vmap)", ekf_rts_batch, ys_j)
    add("floor: sigma points through f only", model_floor, ys_j)
    add("floor: f + the UKF's kernels", kernel_floor, ys_j)
    add("floor: f + the EKF+RTS's kernels", ekf_rts_floor, ys_j)

    # --- dynamax: same model; its first step conditions the initial belief directly, so give it
    # jaxnav's predicted belief about x_1 and compare filtered means from there on.
    try:
        from dynamax.nonlinear_gaussian_ssm import (
            ParamsNLGSSM, UKFHyperParams, extended_kalman_smoother,
            unscented_kalman_filter)

        Tp = min(a.peer_steps, a.steps)
        ys_p = ys_j[:, :Tp]

        def dyn_params(m1, P1):
            return ParamsNLGSSM(m1, P1, l96, jnp.asarray(Q), observe, jnp.asarray(R))

        hyper = UKFHyperParams(alpha=ALPHA, beta=BETA, kappa=KAPPA)

        def dyn_ukf(ys, m1, P1):
            return jax.vmap(lambda y, m, P: unscented_kalman_filter(dyn_params(m, P), y, hyper,
                                                                    output_fields=["filtered_means", "filtered_covariances"]))(ys, m1, P1)

        def dyn_eks(ys, m1, P1):
            return jax.vmap(lambda y, m, P: extended_kalman_smoother(dyn_params(m, P), y))(ys, m1, P1)

        def first_prediction(filt, ys):  # jaxnav's belief about x_1 before y_1
            res = jax.vmap(lambda y: filt(model, prior, y[:1]))(ys)
            return res.pred_mean[:, 0], res.pred_cov[:, 0]

        add("dynamax UKF", dyn_ukf, ys_p, *first_prediction(lambda *a: jn.ukf(*a, sigma_points=rule), ys_j), steps=Tp)
        add("dynamax EKF+RTS", dyn_eks, ys_p, *first_prediction(jn.ekf, ys_j), steps=Tp)
    except ImportError as e:
        say(f"dynamax not installed ({e}); skipped")

    # Only the filtered means are checked, so only they are kept between calls.
    times = timed_alternately({name: (c, args) for name, (c, args, *_) in impl.items()}, a.repeats,
                              keep=lambda out: out.filtered_means if hasattr(out, "filtered_means") else out[0])
    ukf_mean = times["jaxnav UKF (vmap)"][1]
    ekf_mean = times["jaxnav EKF+RTS (vmap)"][1]
    rmse = float(np.sqrt(np.mean((np.asarray(ukf_mean)[:, 100:, OBS] - ys[:, 100:]) ** 2)))
    say(f"sanity: UKF RMS innovation-like residual on observed components {rmse:.3f} (measurement σ {np.sqrt(R[0,0]):.3f})")

    errs = {}
    if "dynamax UKF" in impl:
        Tp = impl["dynamax UKF"][3]
        errs["dynamax UKF"] = agreement(times["dynamax UKF"][1], ukf_mean[:, :Tp])
        # dynamax smooths over its Tp steps only: compare its filtered means (same data, same time).
        errs["dynamax EKF+RTS"] = agreement(times["dynamax EKF+RTS"][1], ekf_mean[:, :Tp])

    # --- filterpy: its per-step loop on one run.
    filterpy = None
    try:
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        Tf = min(a.filterpy_steps, a.steps)
        pts = MerweScaledSigmaPoints(N, alpha=ALPHA, beta=BETA, kappa=KAPPA)
        f = UnscentedKalmanFilter(dim_x=N, dim_z=3, dt=DT, hx=lambda x: x[OBS], fx=l96_np, points=pts)
        f.x, f.P, f.Q, f.R = np.full(N, FORCING), 4.0 * np.eye(N), Q.copy(), R.copy()
        means = np.empty((Tf, N))
        t = time.perf_counter()
        for k in range(Tf):
            f.predict()
            f.update(ys[0, k])
            means[k] = f.x
        filterpy = (time.perf_counter() - t, Tf)
        errs["filterpy UKF (1 run, loop)"] = agreement(means[None], ukf_mean[:1, :Tf])
    except ImportError as e:
        say(f"filterpy not installed ({e}); skipped")

    say(f"\nAgreement with jaxnav, max |difference| of filtered means over the first {CHECK_STEPS} steps"
          " (and over all):")
    for name, (err, err_all) in errs.items():
        say(f"  {name:32s} {err:.2e}  ({err_all:.2e})")
        if not err < 1e-7:
            raise SystemExit(f"{name} disagrees with jaxnav by {err:.2e}: timings would compare different things")

    say(f"\n{'implementation':34s} {'compile s':>9s} {'run s':>9s} {'µs/step/run':>12s} {'GFLOP/s':>9s}")
    us = {}
    for name, (_, _, comp, steps, runs) in impl.items():
        flops = UKF_KFLOP * 1e3 * steps * runs if "UKF" in name and not name.startswith("floor") else None
        us[name] = row(name, comp, times[name][0], steps, runs, flops)
    if filterpy is not None:
        us["filterpy UKF (1 run, loop)"] = row("filterpy UKF (1 run, loop)", None, filterpy[0], filterpy[1], 1,
                                               UKF_KFLOP * 1e3 * filterpy[1])
    if sharded:
        name = f"jaxnav UKF (sharded, {len(devices)} devices)"
        sharded_err = float(np.max(np.abs(np.asarray(times[name][1]) - np.asarray(ukf_mean))))
        say(f"sharded UKF equals the single-device run to {sharded_err:.1e}; sharding speed-up "
            f"{us['jaxnav UKF (vmap)'] / us[name]:.2f}x (peers below are single-device, like the other jaxnav rows)")
    u_ukf, u_ekf = us["jaxnav UKF (vmap)"], us["jaxnav EKF+RTS (vmap)"]
    u_floor, u_kernels = us["floor: sigma points through f only"], us["floor: f + the UKF's kernels"]
    say("\nSpeed ratios (peer µs per step per run / jaxnav's; >1 means jaxnav is faster):")
    for name in [n for n in us if not n.startswith(("jaxnav", "floor"))]:
        say(f"  jaxnav vs {name:32s} {us[name] / (u_ekf if 'EKF' in name else u_ukf):8.2f}x")
    say(f"  jaxnav UKF against the model-only floor: {u_ukf / u_floor:.2f}x the floor's time")
    say(f"  the kernel floor is {u_kernels / u_floor:.2f}x the model-only floor, and jaxnav's UKF "
        f"{u_ukf / u_kernels:.2f}x the kernel floor")
    u_ekf_kernels = us["floor: f + the EKF+RTS's kernels"]
    say(f"  jaxnav EKF+RTS against its kernel floor: {u_ekf / u_ekf_kernels:.2f}x")
    if "dynamax UKF" in us:
        say(f"  a UKF at 2x dynamax needs {us['dynamax UKF'] / 2:.1f} µs and one at 1.5x the model-only floor "
            f"{1.5 * u_floor:.1f} µs per step per run; f and the UKF's unavoidable kernels alone take {u_kernels:.1f}")
        say(f"  an EKF+RTS at 1.5x dynamax needs {us['dynamax EKF+RTS'] / 1.5:.1f} µs; f, its Jacobians and the "
            f"EKF+RTS's kernels alone take {u_ekf_kernels:.1f}")
    say(f"GFLOP/s counts a nominal {UKF_KFLOP} kflop per UKF step (UKF rows only).")
    say.write(results_dir(__file__, a.out), "perf_gaussian", "jaxnav against dynamax and filterpy on Lorenz-96",
              {"args": vars(a), "rows": ROWS})


if __name__ == "__main__":
    main()
