"""A small α × Q-scale sweep of the UKF, used by test_sweep.py, also as a subprocess:
``python sweep_job.py OUT [--die-after N] [--chunk C] [--process I --processes P --port PORT]``
(SIGKILL itself inside the N-th batched evaluation; join P processes by jax.distributed). The
kill switch comes from the environment, not from fn, so the killed and the resumed sweep run the
same fn (a sweep refuses to resume with a different one)."""

import argparse
import os
import signal

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402

import jaxnav as jn  # noqa: E402
from jaxnav.learn import sweep  # noqa: E402

GRID = {"alpha": [0.1, 0.5, 1.0], "q_scale": [0.5, 2.0]}
SEEDS, CHUNK, T = 8, 2, 40
_calls = [0]


DIE_AFTER = "JAXNAV_SWEEP_JOB_DIE_AFTER"


def make_fn():
    def tick(_):
        _calls[0] += 1
        if _calls[0] >= int(os.environ[DIE_AFTER]):
            os.kill(os.getpid(), signal.SIGKILL)

    def fn(params, key):
        def f(x):
            return jnp.array([x[0] + 0.1 * x[1], x[1] - 0.1 * jnp.sin(x[0])])

        def h(x):
            return jnp.sin(x[:1])

        model = jn.GaussianSSM(f=f, h=h, Q=0.01 * jnp.eye(2), R=0.1 * jnp.eye(1))
        kx, ky = jax.random.split(key)
        w = 0.1 * jax.random.normal(kx, (T, 2))
        xs = jax.lax.scan(lambda x, wk: (f(x) + wk, f(x) + wk), jnp.array([0.5, 0.0]), w)[1]
        ys = jnp.sin(xs[:, :1]) + jnp.sqrt(0.1) * jax.random.normal(ky, (T, 1))
        filt = jn.GaussianSSM(f=f, h=h, Q=params["q_scale"] * model.Q, R=model.R)
        res = jn.ukf(filt, jn.Gaussian(jnp.array([0.5, 0.0]), 0.1 * jnp.eye(2)), ys,
                     sigma_points=jn.ScaledSigmaPoints(alpha=params["alpha"]))
        if os.environ.get(DIE_AFTER):
            jax.debug.callback(tick, res.log_likelihood)
        return {"nll": -res.log_likelihood, "rmse": jnp.sqrt(jnp.mean((res.mean - xs) ** 2))}

    return fn


def run(out, chunk=CHUNK):
    return sweep(make_fn(), GRID, SEEDS, out, chunk=chunk, progress=False)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--die-after", type=int)
    ap.add_argument("--chunk", type=int, default=CHUNK)
    ap.add_argument("--process", type=int)
    ap.add_argument("--processes", type=int)
    ap.add_argument("--port", type=int)
    a = ap.parse_args()
    if a.processes:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(f"localhost:{a.port}", num_processes=a.processes, process_id=a.process)
    print("devices", jax.device_count(), "processes", jax.process_count(), flush=True)
    if a.die_after:
        os.environ[DIE_AFTER] = str(a.die_after)
    run(a.out, a.chunk)
