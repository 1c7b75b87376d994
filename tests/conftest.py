import os
import sys
from pathlib import Path

# jaxnav's XLA setting (jaxnav.core.xla_defaults) before JAX starts: the suite's programs
# compile and run faster at optimization level 0; the notebooks' kernels and the command-line
# runs the tests start inherit it.
from jaxnav.core.xla_defaults import cpu_compile_defaults  # noqa: E402

cpu_compile_defaults()

# Tests compare against float64 references; float32 behaviour is tested explicitly with
# `jax.enable_x64(False)` where it matters.
import jax

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).parent))

# The command line keeps compiled programs in a user cache folder by default; tests that call
# it keep theirs in a temporary folder of their own instead.
import tempfile  # noqa: E402

import pytest  # noqa: E402

os.environ.setdefault("JAXNAV_CACHE_DIR", tempfile.mkdtemp(prefix="jaxnav-test-cache-"))

# Both workers keep their compiled programs in that folder from the start (JAX's persistent
# cache, keyed by the program's text): a program one worker or test compiled, another loads.
# It starts empty each session, so the suite's time is still that of a cold start.
jax.config.update("jax_compilation_cache_dir", os.environ["JAXNAV_CACHE_DIR"])

# Most of the suite's time is XLA compiling programs that then run for milliseconds, so the
# tests compile with LLVM's cheap settings (JAX's own switch for when optimizing costs more than
# it saves: the same HLO passes, backend optimization level 0), with the same assertions. The variable reaches the notebooks' kernels and the command-line runs the
# tests start. JAXNAV_TEST_OPTIMIZED=1 runs the suite with the optimized builds users get.
# The few tests whose programs run for longer than they compile are marked `optimized` and
# compile as users' programs do.
CHEAP_COMPILES = os.environ.get("JAXNAV_TEST_OPTIMIZED", "0") != "1"
if CHEAP_COMPILES:
    os.environ["JAX_DISABLE_MOST_OPTIMIZATIONS"] = "1"
    jax.config.update("jax_disable_most_optimizations", True)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)

# The workers take whole files (--dist loadfile) in collection order (--no-loadscope-reorder:
# xdist would otherwise order the files by their number of tests): the longest files first
# (longest-processing-time scheduling), so the suite does not end on one worker running a long
# file while the other idles. By the suite's measured durations; the rest keep their order.
LONGEST_FIRST = ["test_ins_filters.py", "test_notebooks.py", "test_particle.py", "test_adaptive.py", "test_learn.py",
                 "test_process_tune.py", "test_ins_mixed.py", "test_iterated.py", "test_parallel.py",
                 "test_calibration.py", "test_sweep.py", "test_adaptive_models.py", "test_cli.py",
                 "test_notebooks_process.py", "test_particle_smoothers.py", "test_nav_scenarios.py",
                 "test_process.py", "test_linear_exact.py", "test_nav_handheld.py", "test_particle_gradient.py",
                 "test_bad_input_filters.py", "test_nominal.py", "test_transforms.py", "test_square_root.py",
                 "test_api.py", "test_nav_mechanization.py", "test_docs.py", "test_real_data.py",
                 "test_error_processes.py", "test_particle_ins.py", "test_prebatch.py", "test_robustness.py",
                 "test_nav_imu.py", "test_post.py", "test_bad_input_cli_sweep.py", "test_paper_scripts.py",
                 "test_presets.py", "test_field.py"]


@pytest.fixture(autouse=True)
def _optimized_compiles(request):
    if CHEAP_COMPILES and request.node.get_closest_marker("optimized"):
        jax.config.update("jax_disable_most_optimizations", False)
        yield
        jax.config.update("jax_disable_most_optimizations", True)
    else:
        yield


@pytest.fixture
def compiles(caplog):
    """``with compiles() as names:`` collects the programs XLA compiles inside the block (JAX's
    "Compiling ..." log lines, cut to 150 characters) into ``names``, filled when it exits."""
    import contextlib
    import logging

    @contextlib.contextmanager
    def watch():
        names: list[str] = []
        with jax.log_compiles(True), caplog.at_level(logging.WARNING, logger="jax._src.interpreters.pxla"):
            start = len(caplog.records)
            yield names
        names += [r.getMessage()[:150] for r in caplog.records[start:] if r.getMessage().startswith("Compiling")]

    return watch


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the order within a file kept
