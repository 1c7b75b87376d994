import sys
from pathlib import Path

# Tests compare against float64 references; float32 behaviour is tested explicitly with
# `jax.enable_x64(False)` where it matters.
import jax

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(Path(__file__).parent))
