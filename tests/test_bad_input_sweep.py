"""Sweeps that cannot mix two functions' results: every way two different functions can share a
qualified name is refused when the second sweeps into the first's folder, naming what differs;
an unfingerprintable function needs version=; the same function resumes."""

import functools
import shutil
import threading

import jax
import numpy as np
import pytest

from jaxnav.learn import sweep
from jaxnav.learn.fingerprint import Unfingerprintable, fingerprint

GRID = {"x": [1.0, 2.0]}


def _run(fn, out, **kw):
    return sweep(fn, GRID, 2, out, chunk=2, progress=False, **kw)


def _lambdas():
    f = lambda params, key: {"a": params["x"] + 0.0 * jax.random.normal(key)}  # noqa: E731
    g = lambda params, key: {"a": 2.0 * params["x"] + 0.0 * jax.random.normal(key)}  # noqa: E731
    return f, g


def _factory(c):
    def fn(params, key):
        return {"a": c * params["x"] + 0.0 * jax.random.normal(key)}

    return fn


def _scaled(params, key, scale=1.0):
    return {"a": scale * params["x"] + 0.0 * jax.random.normal(key)}


class Scaled:
    def __init__(self, scale):
        self.scale = scale

    def __call__(self, params, key):
        return {"a": self.scale * params["x"] + 0.0 * jax.random.normal(key)}


def _redefined():
    def fn(params, key):
        return {"a": params["x"] + 0.0 * jax.random.normal(key)}

    first = fn

    def fn(params, key):  # noqa: F811 (the point: the same name, other code)
        return {"a": params["x"] - 1.0 + 0.0 * jax.random.normal(key)}

    return first, fn


CASES = {
    "two lambdas of one function": (*_lambdas(), "fn's code"),
    "two closures of one factory": (_factory(1.0), _factory(2000.0), "the values fn closes over"),
    "two partials of one function": (functools.partial(_scaled, scale=1.0), functools.partial(_scaled, scale=3.0),
                                     "the values fn closes over"),
    "a function redefined under its name": (*_redefined(), "fn's code"),
    "two instances of one callable class": (Scaled(1.0), Scaled(5.0), "the values fn closes over"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_different_function_is_refused(case, tmp_path):
    first, second, field = CASES[case]
    assert fingerprint(first)["function"] == fingerprint(second)["function"]  # the name alone would not tell
    a = _run(first, tmp_path / "sw")
    with pytest.raises(ValueError, match="holds a different sweep") as e:
        _run(second, tmp_path / "sw")
    assert field in str(e.value) and "to start fresh" in str(e.value)
    np.testing.assert_array_equal(_run(first, tmp_path / "sw")["a"], a["a"])  # the same function resumes
    assert not np.array_equal(_run(second, tmp_path / "fresh")["a"], a["a"])  # and they do compute differently


def test_an_interrupted_sweep_is_not_resumed_by_another_closure(tmp_path):
    """Half the chunks of one closure on disk (as an interruption leaves them): another closure
    is refused instead of filling in the rest; the same closure completes it."""
    out = tmp_path / "sw"
    full = _run(_factory(1.0), out)
    (out / "results.npz").unlink()
    for path in sorted((out / "chunks").glob("*.npz"))[1:]:
        path.unlink()
    with pytest.raises(ValueError, match="the values fn closes over"):
        _run(_factory(2000.0), out)
    np.testing.assert_array_equal(_run(_factory(1.0), out)["a"], full["a"])


def test_an_equal_closure_made_again_resumes(tmp_path):
    """Fingerprints follow values, not identities: a closure made again with equal values, an
    equal partial and an equal instance count as the same function."""
    for make in (lambda: _factory(np.float64(2.0)), lambda: functools.partial(_scaled, scale=2.0), lambda: Scaled(2.0)):
        assert fingerprint(make()) == fingerprint(make())
    out = tmp_path / "sw"
    a = _run(_factory(np.arange(3.0)), out)
    shutil.rmtree(out / "chunks")
    np.testing.assert_array_equal(_run(_factory(np.arange(3.0)), out)["a"], a["a"])


def test_a_function_that_cannot_be_fingerprinted_needs_a_version(tmp_path):
    lock = threading.Lock()

    def fn(params, key):
        with lock:
            pass
        return {"a": params["x"] + 0.0 * jax.random.normal(key)}

    with pytest.raises(Unfingerprintable, match="'lock'"):
        fingerprint(fn)
    with pytest.raises(ValueError, match="pass version="):
        _run(fn, tmp_path / "sw")
    _run(fn, tmp_path / "sw", version="locked-1")
    with pytest.raises(ValueError, match="version="):
        _run(fn, tmp_path / "sw", version="locked-2")
