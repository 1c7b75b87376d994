"""The documentation's runnable examples run, and the notebooks are stored with their outputs.

A fenced ``python`` block right after a ``<!-- runnable -->`` line is runnable; a page's
runnable blocks run in order in one namespace, as a reader would paste them. Other blocks are
illustrations (they name a user's own model or data) and are not run.
"""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# Symlinked folders (the notebooks and the benchmark results) are not pages written here.
PAGES = [ROOT / "README.md"] + sorted(p for p in (ROOT / "docs").rglob("*.md")
                                      if not {"notebooks", "benchmark-results"} & set(p.relative_to(ROOT / "docs").parts))
RUNNABLE = re.compile(r"^<!-- runnable -->\n```python\n(.*?)^```", re.S | re.M)


def blocks(path: Path) -> list[str]:
    return RUNNABLE.findall(path.read_text())


WITH_BLOCKS = [p for p in PAGES if blocks(p)]


def test_pages_have_runnable_examples():
    names = {p.relative_to(ROOT).as_posix() for p in WITH_BLOCKS}
    assert {"README.md", "docs/getting-started.md", "docs/guides/gaussian.md"} <= names


@pytest.mark.parametrize("page", WITH_BLOCKS, ids=[p.relative_to(ROOT).as_posix() for p in WITH_BLOCKS])
def test_runnable_blocks_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # an example that writes files writes them here
    namespace: dict = {"__name__": "__docs__"}
    for i, code in enumerate(blocks(page)):
        exec(compile(code, f"{page.name}[block {i}]", "exec"), namespace)


NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_stored_executed(path):
    """The site renders the stored copy: every code cell ran, none failed (refresh them with
    ``python docs/execute_notebooks.py``)."""
    cells = [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    assert cells and all(c["execution_count"] is not None for c in cells), "stored without outputs"
    assert not [o for c in cells for o in c["outputs"] if o["output_type"] == "error"]


def test_every_notebook_is_in_the_site():
    nav = (ROOT / "mkdocs.yml").read_text()
    assert [p.name for p in NOTEBOOKS if f"notebooks/{p.name}" not in nav] == []


INCLUDE = re.compile(r'--8<-- "(benchmarks/results/[^":]+)')
RESULT_LINK = re.compile(r"\]\(((?:\.\./)*benchmark-results/[^)#]+)\)")
README_RESULT_LINK = re.compile(r"\]\((benchmarks/results/[^)#]+)\)")


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(ROOT).as_posix() for p in PAGES])
def test_results_a_page_shows_are_committed(page):
    """Every results file a page includes or links exists in the checkout (the numbers on the
    pages come from those files, not from typing)."""
    text = page.read_text()
    missing = [f for f in INCLUDE.findall(text) if not (ROOT / f).is_file()]
    missing += [f for f in RESULT_LINK.findall(text) if not (page.parent / f).resolve().is_file()]
    missing += [f for f in README_RESULT_LINK.findall(text) if not (ROOT / f).is_file()]
    assert not missing, missing
