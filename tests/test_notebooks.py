"""The notebooks execute (each in its own kernel)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

FOLDER = Path(__file__).parent.parent / "notebooks"
# The tours here, the processing notebooks in test_notebooks_process.py: two files, so that the
# suite's workers (one file each) share them.
NOTEBOOKS = sorted(FOLDER.glob("tour_*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path):
    run_notebook(path)


def run_notebook(path: Path) -> None:
    """Execute the notebook in its own kernel; no cell may raise."""
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3").execute(cwd=str(path.parent))
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
