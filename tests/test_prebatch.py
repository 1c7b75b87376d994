"""jaxnav.core.prebatch.scan: lax.scan's values, with the carry batched up front exactly where
vmap's fixpoint would batch it (no more, so shared covariances stay shared)."""

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxnav.core import prebatch


def _kf_step(F, H, Q, R):
    """A linear Kalman filter step: its covariance depends on neither the measurement nor the mean."""
    def step(carry, y):
        m, P = carry
        m, P = F @ m, F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = jnp.linalg.solve(S, H @ P).T
        m, P = m + K @ (y - H @ m), P - K @ S @ K.T
        return (m, P), m
    return step


def _ekf_step(Q, R):
    """A nonlinear (pendulum) EKF step: its covariance depends on the mean through the Jacobian."""
    f = lambda x: jnp.array([x[0] + 0.1 * x[1], x[1] - 0.1 * jnp.sin(x[0])])  # noqa: E731
    h = lambda x: jnp.array([jnp.sin(x[0])])  # noqa: E731

    def step(carry, y):
        m, P = carry
        F = jax.jacfwd(f)(m)
        m, P = f(m), F @ P @ F.T + Q
        H = jax.jacfwd(h)(m)
        S = H @ P @ H.T + R
        K = jnp.linalg.solve(S, H @ P).T
        m, P = m + K @ (y - h(m)), P - K @ S @ K.T
        return (m, P), (m, jnp.trace(P))
    return step


def _scan_carry_shapes(jaxpr) -> list[tuple]:
    """The carry shapes of the outermost scan in a program."""
    eqn = next(e for e in jaxpr.jaxpr.eqns if e.primitive.name == "scan")
    nc, ncar = eqn.params["num_consts"], eqn.params["num_carry"]
    return [v.aval.shape for v in eqn.invars[nc:nc + ncar]]


def _case(step, nx=2, T=30, B=4):
    ys = jax.random.normal(jax.random.key(0), (B, T, 1))
    m0 = jax.random.normal(jax.random.key(1), (B, nx))
    P0 = jnp.eye(nx)

    def run(scan, m0, ys):
        return scan(step, (m0, P0), ys)
    return run, m0, ys


def test_values_are_those_of_lax_scan_under_vmap_jit_and_grad():
    F, H = jnp.array([[1.0, 0.1], [0.0, 1.0]]), jnp.array([[1.0, 0.0]])
    for step in (_kf_step(F, H, 0.01 * jnp.eye(2), jnp.eye(1)), _ekf_step(0.01 * jnp.eye(2), 0.1 * jnp.eye(1))):
        run, m0, ys = _case(step)
        ref = jax.jit(jax.vmap(lambda m, y: run(lax.scan, m, y)))(m0, ys)
        got = jax.jit(jax.vmap(lambda m, y: run(prebatch.scan, m, y)))(m0, ys)
        jax.tree.map(lambda a, b: np.testing.assert_array_equal(a, b), got, ref)
        loss = lambda scan: lambda m: jnp.sum(run(scan, m, ys[0])[1][0] ** 2)  # noqa: E731
        np.testing.assert_array_equal(jax.grad(loss(prebatch.scan))(m0[0]), jax.grad(loss(lax.scan))(m0[0]))


def test_carry_enters_batched_only_where_the_loop_batches_it():
    F, H = jnp.array([[1.0, 0.1], [0.0, 1.0]]), jnp.array([[1.0, 0.0]])
    B, nx = 4, 2
    # Linear: the covariance never meets the batched mean or measurements, so it stays one
    # matrix for all runs (as lax.scan keeps it); only the mean is batched.
    run, m0, ys = _case(_kf_step(F, H, 0.01 * jnp.eye(2), jnp.eye(1)), B=B)
    for scan in (lax.scan, prebatch.scan):
        shapes = _scan_carry_shapes(jax.make_jaxpr(jax.vmap(lambda m, y: run(scan, m, y)))(m0, ys))
        assert shapes == [(B, nx), (nx, nx)]
    # Nonlinear: the covariance is per-run after one step; prebatch's scan enters with it batched
    # (lax.scan reaches the same pattern by batching the body twice).
    run, m0, ys = _case(_ekf_step(0.01 * jnp.eye(2), 0.1 * jnp.eye(1)), B=B)
    for scan in (lax.scan, prebatch.scan):
        shapes = _scan_carry_shapes(jax.make_jaxpr(jax.vmap(lambda m, y: run(scan, m, y)))(m0, ys))
        assert shapes == [(B, nx), (B, nx, nx)]


def test_the_body_is_batched_once_where_lax_scan_batches_it_twice(monkeypatch):
    from jax._src.interpreters import batching
    from jax._src.lax.control_flow import loops
    calls = []
    original = loops.batching.batch_jaxpr

    def counting(*a, **k):
        calls.append(len(a[0].jaxpr.eqns))
        return original(*a, **k)
    monkeypatch.setattr(loops.batching, "batch_jaxpr", counting)
    assert loops.batching is batching
    run, m0, ys = _case(_ekf_step(0.01 * jnp.eye(2), 0.1 * jnp.eye(1)))
    counts = {}
    for name, scan in (("lax", lax.scan), ("prebatch", prebatch.scan)):
        calls.clear()
        jax.make_jaxpr(jax.vmap(lambda m, y: run(scan, m, y)))(m0, ys)
        counts[name] = calls.count(max(calls))  # passes over the (largest) loop body
    assert counts == {"lax": 2, "prebatch": 1}


def test_carry_without_a_batched_source_and_keys_pass_through():
    # A PRNG key and an integer counter in the carry; nothing batched outside vmap.
    def step(c, x):
        k, n, s = c
        k, sub = jax.random.split(k)
        return (k, n + 1, s + x * jax.random.normal(sub)), n

    init = (jax.random.key(3), jnp.int32(0), jnp.float64(0.0) if jax.config.jax_enable_x64 else jnp.float32(0.0))
    xs = jnp.arange(5.0, dtype=init[2].dtype)
    ref, got = lax.scan(step, init, xs), prebatch.scan(step, init, xs)
    np.testing.assert_array_equal(jax.random.key_data(got[0][0]), jax.random.key_data(ref[0][0]))
    jax.tree.map(np.testing.assert_array_equal, (got[0][1:], got[1]), (ref[0][1:], ref[1]))
    # Under vmap over the keys: every leaf becomes per-run.
    keys = jax.random.split(jax.random.key(4), 3)
    vm = jax.vmap(lambda k: prebatch.scan(step, (k, init[1], init[2]), xs))(keys)
    vr = jax.vmap(lambda k: lax.scan(step, (k, init[1], init[2]), xs))(keys)
    np.testing.assert_array_equal(vm[0][2], vr[0][2])


def test_xla_sees_the_program_lax_scan_gives():
    """The marks leave no operation behind: the lowered programs hold the same operations (up to
    the generated names and the order of the hoisted constants), with and without vmap."""
    import re

    def ops(text):
        return sorted(re.sub(r"(\w+)_\d+\b", r"\1", text).splitlines())
    run, m0, ys = _case(_ekf_step(0.01 * jnp.eye(2), 0.1 * jnp.eye(1)))
    for program in (lambda scan: jax.vmap(lambda m, y: run(scan, m, y)), lambda scan: lambda m, y: run(scan, m[0], y[0])):
        a, b = (jax.jit(program(scan)).lower(m0, ys).as_text() for scan in (lax.scan, prebatch.scan))
        assert ops(a) == ops(b)
