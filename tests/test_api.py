"""The public API's contract: every exported name documents its arguments, every public filter
and smoother takes keyword-only options, and the shared Monte Carlo runner never reuses a
compiled program for a configuration that differs in what reaches it."""

import dataclasses
import inspect
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxnav as jn
from jaxnav.experiments import ins_study as S
from jaxnav.core import montecarlo as mc


def _documented(doc: str, name: str) -> bool:
    return re.search(rf"(?<![\w]){re.escape(name)}(?![\w])", doc) is not None


@pytest.mark.parametrize("name", jn.__all__)
def test_public_names_document_their_arguments(name):
    obj = getattr(jn, name)
    doc = inspect.getdoc(obj)
    assert doc, f"{name} has no docstring"
    if inspect.isclass(obj):
        fields = [f.name for f in dataclasses.fields(obj)] if dataclasses.is_dataclass(obj) else []
        missing = [f for f in fields if not _documented(doc, f)]
    elif callable(obj):
        params = [p.name for p in inspect.signature(obj).parameters.values()
                  if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
        missing = [p for p in params if not _documented(doc, p)]
        assert "Args:" in doc and "Returns:" in doc, f"{name}'s docstring needs Args: and Returns: sections"
    else:
        missing = []
    assert not missing, f"{name}'s docstring does not mention {missing}"


FILTERS = ["ekf", "ukf", "gaussian_filter", "bootstrap_pf", "upf", "particle_filter", "rbpf", "rbupf"]
SMOOTHERS = {"rts": 3, "urts": 3, "gaussian_smoother": 3, "two_filter_smoother": 4, "ups": 3, "rbps": 2, "ffbs": 2,
             "lineage_mean": 2}


@pytest.mark.parametrize("name", FILTERS + sorted(SMOOTHERS))
def test_options_are_keyword_only(name):
    params = list(inspect.signature(getattr(jn, name)).parameters.values())
    positional = [p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD]
    assert len(positional) == SMOOTHERS.get(name, 3), (name, positional)


@dataclasses.dataclass(frozen=True)
class _Toy:
    """A run whose every field reaches the trace: a static shape, a branch and a scale."""

    n: int = 3
    kind: str = "sum"
    scale: float = 1.0

    def __call__(self, key, offset):
        x = jax.random.normal(key, (self.n,)) * self.scale + offset
        return {"y": jnp.sum(x) if self.kind == "sum" else jnp.max(x)}


def _fresh(fn, args, runs):
    mc._compiled.cache_clear()
    return mc.monte_carlo(fn, args, runs=runs, chunk=2, progress=False)[0]


def test_runner_never_reuses_a_stale_program():
    """Every configuration, run after the others in one process, gives what it gives with an
    empty program cache; a new array value reuses the program, a new field compiles one."""
    base, offset = _Toy(), jnp.zeros(())
    variants = [(base, offset), (base, jnp.ones(())), (dataclasses.replace(base, n=4), offset),
                (dataclasses.replace(base, kind="max"), offset), (dataclasses.replace(base, scale=2.0), offset)]
    expected = [_fresh(fn, (a,), 5)["y"] for fn, a in variants]
    mc._compiled.cache_clear()
    for (fn, a), want in zip(variants, expected):
        got, _ = mc.monte_carlo(fn, (a,), runs=5, chunk=2, progress=False)
        np.testing.assert_array_equal(got["y"], want)
    assert mc._compiled.cache_info().currsize == 4  # the new offset value reused the base program
    assert len({tuple(np.round(e, 12)) for e in expected}) == len(expected)  # each variant computes something else


def test_compiles_of_one_program_take_turns_under_a_cache(tmp_path, monkeypatch):
    """With a persistent cache on, the runner holds a lock per program while compiling (worker
    processes starting one program together compile it once; the others then load it): two
    threads entering for the same lowered program do not overlap, for different programs they
    may; without a cache nothing is locked."""
    import threading
    import time

    low_a = jax.jit(lambda x: x + 1).lower(jnp.zeros(3))
    low_b = jax.jit(lambda x: x * 2).lower(jnp.zeros(3))
    monkeypatch.setattr(mc, "_cache_dir", lambda: str(tmp_path))
    spans = {}

    def hold(name, lowered):
        with mc._compiling_alone(lowered):
            t0 = time.perf_counter()
            time.sleep(0.2)
            spans[name] = (t0, time.perf_counter())

    def overlap(pairs):
        threads = [threading.Thread(target=hold, args=p) for p in pairs]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        (a0, a1), (b0, b1) = spans.values()
        spans.clear()
        return a0 < b1 and b0 < a1

    assert not overlap([("a", low_a), ("a2", low_a)])
    assert overlap([("a", low_a), ("b", low_b)])
    assert len(list((tmp_path / "jaxnav-locks").glob("*.lock"))) == 2
    monkeypatch.setattr(mc, "_cache_dir", lambda: None)
    assert overlap([("a", low_a), ("a2", low_a)])


def test_runner_results_do_not_depend_on_chunking():
    a, _ = mc.monte_carlo(_Toy(), (jnp.zeros(()),), runs=7, chunk=3, progress=False)
    b, _ = mc.monte_carlo(_Toy(), (jnp.zeros(()),), runs=7, chunk=7, progress=False)
    np.testing.assert_allclose(a["y"], b["y"], rtol=1e-14)
    with pytest.raises(ValueError, match="runs"):
        mc.monte_carlo(_Toy(), (jnp.zeros(()),), runs=0)
    with pytest.raises(ValueError, match="chunk"):
        mc.monte_carlo(_Toy(), (jnp.zeros(()),), runs=2, chunk=0)


# Study fields that only choose which programs run; every other field must reach each program
# both configurations run, as its structure (a new program) or its data (new argument values).
SELECTORS = {"filters", "smooth"}
# The EKFs have no α, only the held readings of the report's EKF hold a transition matrix, and
# none of its readings has blocks: those programs are rightly shared.
UNUSED = {("alpha", "EKF"), ("hold", "EKF"), ("hold", "UKF"), ("hold", S.OPEN_LOOP)}
UNUSED |= {(field, name) for field in ("alpha", "block") for name in S.READINGS}
PERTURB = {"scenario": "handheld_sweep", "grade": "LN-100", "noise": "apd", "ranging": "total_station",
           "baseline": 500.0, "interval": 0.5, "alpha": 0.5, "filters": ("EKF",), "smooth": True,
           "scenario_kwargs": {"length": 6.0}, "init_sigma": (0.02, 0.01, 0.001), "hold": 2, "block": 5}


def _programs(cfg):
    setup = S.prepare(cfg)
    programs = {("scores", n): (setup, {n: cfg.method(n)}) for n in cfg.filters}  # one filter's share of it
    if cfg.smooth:
        programs.update({("mid_gap", n): (setup, cfg.method(n)) for n in cfg.filters})
    return {(k, n): (mc.program_key(getattr(S, k), args), jax.tree.leaves(args)) for (k, n), args in programs.items()}


def test_study_configs_never_share_a_program_they_compute_differently():
    assert set(PERTURB) == {f.name for f in dataclasses.fields(S.StudyConfig)}, "a new field needs a case here"
    base = S.StudyConfig(scenario="handheld_swing", filters=("EKF", "UKF") + S.READINGS)
    ref = _programs(base)
    for field, value in PERTURB.items():
        other = _programs(dataclasses.replace(base, **{field: value}))
        for name in set(ref) & set(other):
            (key_a, values_a), (key_b, values_b) = ref[name], other[name]
            if key_a != key_b:
                continue  # a program of its own
            differs = any(not np.array_equal(a, b) for a, b in zip(values_a, values_b))
            legit = field in SELECTORS or (field, name[1]) in UNUSED
            assert differs or legit, f"{field}={value!r} reuses {name}'s program with the same data"


def test_a_second_filter_call_on_the_same_model_compiles_nothing(compiles):
    """The checks before tracing evaluate Q and R at the prior by a program compiled once per
    model structure: on an interval model (Q by a scan over the block's steps) a second call,
    on other data, compiles nothing (eagerly, the checks' scan compiled again on every call)."""
    from models import lorenz_model

    model = jn.interval(lorenz_model())
    prior = jn.Gaussian(jnp.ones(6), jnp.eye(6))
    us = jnp.zeros((8, 4, 1))  # 8 blocks of 4 steps
    ys = jax.random.normal(jax.random.PRNGKey(0), (2, 8, 3))
    first = jn.ekf(model, prior, ys[0], us=us)
    with compiles() as names:
        again = jn.ekf(model, prior, ys[1], us=us)
    assert not names
    assert not np.allclose(first.mean, again.mean)
