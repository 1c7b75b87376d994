"""Execute the notebooks in place, so that the site renders them with their outputs.

    python docs/execute_notebooks.py [notebooks/NAME.ipynb ...]

The tests execute them again (tests/test_notebooks*.py) and check that the stored copies carry
outputs; run this after changing a notebook or what it shows.
"""

import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient

FOLDER = Path(__file__).resolve().parent.parent / "notebooks"


def execute(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3").execute(cwd=str(path.parent))
    for cell in nb.cells:  # keep diffs to what changed: no timings in the stored copy
        cell.get("metadata", {}).pop("execution", None)
    nbformat.write(nb, path)


if __name__ == "__main__":
    paths = [Path(p) for p in sys.argv[1:]] or sorted(FOLDER.glob("*.ipynb"))
    for p in paths:
        print(p.name, flush=True)
        execute(p)
