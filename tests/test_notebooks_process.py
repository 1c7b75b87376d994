"""The processing notebooks execute (each in its own kernel)."""

import pytest

from test_notebooks import FOLDER, run_notebook

NOTEBOOKS = sorted(FOLDER.glob("process_*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path):
    run_notebook(path)
