import sys
from pathlib import Path

# Tests compare against float64 references; float32 behaviour is tested explicitly with
# `jax.enable_x64(False)` where it matters.
import jax

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).parent))

# The command line keeps compiled programs in a user cache folder by default; tests that call
# it keep theirs in a temporary folder of their own instead.
import os  # noqa: E402
import tempfile  # noqa: E402

os.environ.setdefault("JAXNAV_CACHE_DIR", tempfile.mkdtemp(prefix="jaxnav-test-cache-"))
# One worker per core (addopts): XLA's own intra-op threads would only oversubscribe the cores
# (measured: 7 % off the two heaviest files' wall time). Set before any backend starts; worker
# processes and notebook kernels inherit it.
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
