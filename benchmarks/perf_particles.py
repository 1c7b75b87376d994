"""Particle-filter throughput: jaxnav's bootstrap PF and UPF against the `particles` library.

    python benchmarks/perf_particles.py [--steps 100] [--counts 100 1000 10000 100000]

Both run the bootstrap filter (systematic resampling when ESS < N/2) on the same data from a
1-D linear-Gaussian AR(1) model, in this process; both log-likelihood estimates are printed
beside the exact Kalman value as a check. Prints time per step against particle count, jaxnav's
compile time separately, medians of --repeats runs, and the ratio. jaxnav runs three ways: the
defaults (whatever the key, the filters draw from SplitMix64 streams seeded by it, and the
bootstrap filter's draws are float32) and with float64 draws (``noise_dtype=None``). The UPF rows (jaxnav only: `particles` has
no UPF) show the cost of a UKF per particle.

`particles` pins numpy<2, which jax cannot use; it runs with numpy 2 in practice, so install it
with ``pip install --no-deps particles`` (plus numba, scikit-learn, joblib).
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jaxnav as jn  # noqa: E402
from _common import Report, results_dir, timed  # noqa: E402

RHO, SX, SY = 0.9, 0.5, 1.0


def kalman_loglik(ys):
    m, P, ll = 0.0, SX**2 / (1 - RHO**2), 0.0
    for y in ys:  # x_0 stationary; y_1 observes x_1 = ρ x_0 + w, stationary too
        m, P = RHO * m, RHO**2 * P + SX**2
        S = P + SY**2
        ll += -0.5 * (np.log(2 * np.pi * S) + (y - m) ** 2 / S)
        K = P / S
        m, P = m + K * (y - m), (1 - K) * P
    return ll


def simulate(T, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal() * SX / np.sqrt(1 - RHO**2)
    ys = []
    for _ in range(T):
        x = RHO * x + SX * rng.normal()
        ys.append(x + SY * rng.normal())
    return np.array(ys)


def _median(fn, repeats):
    return timed(fn, repeats=repeats)[0]


# name: (key maker, keyword arguments): the defaults (SplitMix64 streams drawn from the key,
# float32 draws for the bootstrap filter), and float64 draws.
VARIANTS = {"default": (jax.random.key, {}), "float64 draws": (jax.random.key, {"noise_dtype": None})}


def jaxnav_rows(ys, counts, repeats, upf=False, variant="default"):
    model = jn.GaussianSSM(f=lambda x: RHO * x, h=lambda x: x, Q=[[SX**2]], R=[[SY**2]])
    prior = jn.Gaussian(jnp.zeros(1), jnp.array([[SX**2 / (1 - RHO**2)]]))
    y = jnp.asarray(ys)[:, None]
    make_key, noise = VARIANTS[variant]
    rows = []
    for n in counts:
        run = jn.upf if upf else jn.bootstrap_pf
        f = jax.jit(lambda k, n=n, run=run: run(model, prior, y, key=k, num_particles=n, **noise).log_likelihood)
        key = make_key(0)
        t = time.perf_counter()
        ll = float(f(key))
        compile_s = time.perf_counter() - t
        run_s = _median(lambda: f(key).block_until_ready(), repeats)
        rows.append((n, compile_s, run_s, ll))
    return rows


def particles_rows(ys, counts, repeats):
    try:
        import particles
        from particles import distributions as dists
        from particles import state_space_models as ssm
    except ImportError:
        return None

    class AR1(ssm.StateSpaceModel):
        def PX0(self):
            return dists.Normal(scale=SX / np.sqrt(1 - RHO**2))

        def PX(self, t, xp):
            return dists.Normal(loc=RHO * xp, scale=SX)

        def PY(self, t, xp, x):
            return dists.Normal(loc=x, scale=SY)

    # particles' time 0 observes x_0; jaxnav's first measurement observes x_1 = ρx_0 + w. Feed
    # particles a prior already moved one step: stationary, so the same law.
    rows = []
    for n in counts:
        def one(n=n):
            fk = ssm.Bootstrap(ssm=AR1(), data=list(ys))
            alg = particles.SMC(fk=fk, N=n, resampling="systematic", ESSrmin=0.5, store_history=False,
                                collect=None, verbose=False)
            alg.run()
            return alg.logLt

        ll = one()
        rows.append((n, _median(one, repeats), ll))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--counts", type=int, nargs="+", default=[100, 1000, 10_000, 100_000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="output folder (default benchmarks/results/perf_particles/)")
    a = ap.parse_args(argv)
    say = Report()
    ys = simulate(a.steps)
    exact = kalman_loglik(ys)
    say(f"AR(1) ρ={RHO}, σx={SX}, σy={SY}; {a.steps} steps; exact log-likelihood {exact:.3f}; "
          f"{jax.device_count()} device(s), {jax.devices()[0].platform}")
    ours = {v: jaxnav_rows(ys, a.counts, a.repeats, variant=v) for v in VARIANTS}
    theirs = particles_rows(ys, a.counts, a.repeats)
    upf = jaxnav_rows(ys, [n for n in a.counts if n <= 10_000], a.repeats, upf=True)
    for v, rows in ours.items():
        say(f"\njaxnav {v}:\n{'N':>8s} {'jaxnav µs/step':>15s} {'compile s':>10s} {'loglik':>9s} "
              f"{'particles µs/step':>18s} {'loglik':>9s} {'ratio':>7s}")
        for i, (n, c, r, ll) in enumerate(rows):
            line = f"{n:8d} {1e6 * r / a.steps:15.1f} {c:10.2f} {ll:9.3f}"
            if theirs:
                tn, tr, tll = theirs[i]
                line += f" {1e6 * tr / a.steps:18.1f} {tll:9.3f} {tr / r:6.1f}x"
            say(line)
    if theirs is None:
        say("(particles not installed: pip install --no-deps particles numba scikit-learn joblib)")
    say(f"\n{'N':>8s} {'jaxnav UPF µs/step':>19s} {'compile s':>10s} {'loglik':>9s}")
    for n, c, r, ll in upf:
        say(f"{n:8d} {1e6 * r / a.steps:19.1f} {c:10.2f} {ll:9.3f}")
    fields = ("particles", "compile_s", "run_s", "log_likelihood")
    say.write(results_dir(__file__, a.out), "perf_particles", "Bootstrap PF and UPF against particles on AR(1)",
              {"args": vars(a), "exact_log_likelihood": exact,
               "jaxnav": {v: [dict(zip(fields, r)) for r in rows] for v, rows in ours.items()},
               "particles": [dict(zip(("particles", "run_s", "log_likelihood"), r)) for r in theirs or []],
               "jaxnav_upf": [dict(zip(fields, r)) for r in upf]})


if __name__ == "__main__":
    main()
