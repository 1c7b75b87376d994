"""The SplitMix64 PRNG (jaxnav.splitmix_key): distributions, independence of split streams,
and that jax.random's key API works with it."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

import jaxnav as jn

N = 1 << 20


def test_uniform_and_normal_distributions():
    key = jn.splitmix_key(0)
    u = np.asarray(jax.random.uniform(key, (N,)))
    counts = np.bincount((u * 64).astype(int), minlength=64)
    assert stats.chisquare(counts).pvalue > 1e-4
    z = np.asarray(jax.random.normal(jax.random.fold_in(key, 1), (N,)))
    se = 1 / np.sqrt(N)
    assert abs(z.mean()) < 5 * se and abs(z.var() - 1) < 5 * np.sqrt(2) * se
    assert stats.kstest(z, "norm").pvalue > 1e-4
    b = np.asarray(jax.random.bits(key, (N,), jnp.uint64))
    ones = np.unpackbits(b.view(np.uint8)).reshape(N, 64).mean(0)  # every bit position fair
    assert np.all(np.abs(ones - 0.5) < 5 * 0.5 / np.sqrt(N))


def test_split_and_folded_streams_are_independent():
    key = jn.splitmix_key(3)
    kids = jax.random.split(key, 64)
    draws = np.asarray(jax.vmap(lambda k: jax.random.normal(k, (4096,)))(kids))
    c = np.corrcoef(draws)[np.triu_indices(64, 1)]  # 2016 pairs of streams
    assert np.abs(c).max() < 5.5 / np.sqrt(4096)
    lag = np.corrcoef(draws[:, :-1].ravel(), draws[:, 1:].ravel())[0, 1]  # within a stream
    assert abs(lag) < 5 / np.sqrt(draws.size)
    data = np.asarray(jax.random.key_data(jnp.concatenate([kids, jax.vmap(lambda i: jax.random.fold_in(key, i))(
        jnp.arange(64))])))
    assert len({tuple(d) for d in data}) == 128  # distinct keys
    again = jax.jit(lambda k: jax.random.normal(jax.random.split(k)[1], (3,)))(key)
    assert np.array_equal(np.asarray(again), np.asarray(jax.random.normal(jax.random.split(key)[1], (3,))))


def test_stream_key_seeds_splitmix_from_any_key():
    """The particle filters' stream key: a SplitMix64 key from any generator's key, the same
    for the same key and distinct across keys (raw or typed, under vmap); a SplitMix64 key is
    kept as it is."""
    from jaxnav.core.prng import stream_key

    raw = jax.random.split(jax.random.PRNGKey(5), 256)
    streams = jax.vmap(stream_key)(raw)
    assert jax.random.key_impl(streams) == jax.random.key_impl(jn.splitmix_key(0))
    data = np.asarray(jax.random.key_data(streams))
    assert len({tuple(d) for d in data}) == 256
    np.testing.assert_array_equal(jax.random.key_data(stream_key(raw[0])), data[0])
    np.testing.assert_array_equal(jax.random.key_data(stream_key(jax.random.wrap_key_data(raw[0]))), data[0])
    sm = jn.splitmix_key(7)
    assert stream_key(sm) is sm
    z = np.asarray(jax.vmap(lambda k: jax.random.normal(k, (2048,)))(streams[:32]))
    c = np.corrcoef(z)[np.triu_indices(32, 1)]
    assert np.abs(c).max() < 5.5 / np.sqrt(2048)
