"""Where a UKF step's time goes on perf_gaussian's problem (Lorenz-96, n = 21, 43 sigma points,
3 observed components, a vmapped batch of runs in a scan over time, float64).

    python benchmarks/perf_ukf_breakdown.py [--runs 64] [--steps 1000]

Times cumulative pieces of jaxnav's UKF step, each as its own scan (µs per step per run, the
median of --repeats): the sigma points alone (Cholesky factor and offsets), then through f,
then their weighted spread (the predicted moments), the whole prediction, the measurement
update alone, the whole step, and ``jaxnav.ukf`` itself; beside them perf_gaussian's floor (the
points through f with no filter around them). Differences between rows are what each piece
costs; the issue's target (within 1.5x of the floor) needs everything but f to fit in half the
floor's time.
"""

from __future__ import annotations

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import jaxnav as jn  # noqa: E402
import perf_gaussian as PG  # noqa: E402
from _common import Report, results_dir  # noqa: E402
from jaxnav.core.update import condition  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="output folder (default benchmarks/results/perf_ukf_breakdown/)")
    a = ap.parse_args(argv)
    B, T, N = a.runs, a.steps, PG.N
    ys = jax.device_put(jnp.asarray(PG.simulate(B, T)), jax.devices()[0])
    model = jn.GaussianSSM(f=PG.l96, h=PG.observe, Q=PG.Q, R=PG.R)
    method = jn.Unscented(jn.ScaledSigmaPoints(PG.ALPHA, PG.BETA, PG.KAPPA))
    m0 = jnp.broadcast_to(jnp.full(N, PG.FORCING), (B, N))
    P0 = jnp.broadcast_to(4.0 * jnp.eye(N), (B, N, N))
    observed = jnp.ones(3, bool)
    eye = jnp.eye(N)

    def timed_scan(step) -> float:
        """µs per step per run of ``step(m, P, y) -> (m, P)`` vmapped over runs, scanned over time."""
        g = jax.jit(lambda ys: lax_scan(lambda c, y: (jax.vmap(step)(*c, y), None), (m0, P0), jnp.swapaxes(ys, 0, 1)))
        g(ys)[0].block_until_ready()
        times = []
        for _ in range(a.repeats):
            t = time.perf_counter()
            g(ys)[0].block_until_ready()
            times.append(time.perf_counter() - t)
        return sorted(times)[len(times) // 2] / (T * B) * 1e6

    def points(m, P, y):
        X = m + method._points(P)[0]  # the Euclidean model's retract
        return m + 1e-9 * X.sum(0), P

    def through_f(m, P, y):
        X = m + method._points(P)[0]  # the Euclidean model's retract
        return m + 1e-9 * jax.vmap(model.transition, in_axes=(0, None))(X, None).sum(0), P

    def spread(m, P, y):
        dx, wm, wc = method._points(P)
        X = m + dx
        Y = jax.vmap(model.transition, in_axes=(0, None))(X, None)
        d, cov, _ = method.rule.spread(Y - Y[0], wm, wc)
        return Y[0] + d, cov + 0.01 * eye

    def predict(m, P, y):
        return method.predict(model, m, P, None)[:2]

    def measure(m, P, y):  # the update of the carried belief (kept bounded by a blend with P0)
        y_hat, S, C, _ = method.measure(model, m, P, None)
        mf, Pf, _, _ = condition(model, m, P, y, observed, y_hat, S, C)
        return mf, 0.999 * Pf + 0.001 * 4.0 * eye

    def full(m, P, y):
        mp, Pp, _ = method.predict(model, m, P, None)
        y_hat, S, C, _ = method.measure(model, mp, Pp, None)
        return condition(model, mp, Pp, y, observed, y_hat, S, C)[:2]

    def floor(ys):  # perf_gaussian's floor: 2n+1 points through f, no filter
        X0 = jnp.broadcast_to(m0[0], (B, 2 * N + 1, N)) + 1e-3 * jnp.arange(2 * N + 1)[:, None]
        return lax_scan(lambda X, y: (jax.vmap(jax.vmap(PG.l96))(X), None), X0, jnp.swapaxes(ys, 0, 1))

    say = Report()
    say(f"Lorenz-96, n={N}, {2 * N + 1} sigma points, m=3, {B} runs x {T} steps, float64; µs per step per run")
    g = jax.jit(floor)
    g(ys)[0].block_until_ready()
    t = time.perf_counter()
    g(ys)[0].block_until_ready()
    rows = {"floor: points through f, no filter": (time.perf_counter() - t) / (T * B) * 1e6}
    for name, step in [("sigma points (Cholesky + offsets)", points), ("... through f", through_f),
                       ("... and their spread", spread), ("prediction (Unscented.predict)", predict),
                       ("measurement update alone", measure), ("whole step", full)]:
        rows[name] = timed_scan(step)
    ukf = jax.jit(lambda ys: jax.vmap(lambda y: jn.ukf(model, jn.Gaussian(m0[0], P0[0]), y,
                                                       sigma_points=method.rule).mean)(ys))
    ukf(ys).block_until_ready()
    t = time.perf_counter()
    ukf(ys).block_until_ready()
    rows["jaxnav.ukf"] = (time.perf_counter() - t) / (T * B) * 1e6
    for name, us in rows.items():
        say(f"{name:38s} {us:7.2f}")
    fl = rows["floor: points through f, no filter"]
    say(f"the filter beyond f: {rows['jaxnav.ukf'] - fl:.1f} µs; the 1.5x-floor target leaves it {0.5 * fl:.1f} µs")
    say.write(results_dir(__file__, a.out), "perf_ukf_breakdown", "Where a UKF step's time goes", rows)


def lax_scan(f, init, xs):
    return jax.lax.scan(f, init, xs)[0]


if __name__ == "__main__":
    main()
