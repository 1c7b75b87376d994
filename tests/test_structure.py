"""The package's shape: layers that only import downwards (the order is written once, in
docs/architecture.md), and benchmark scripts that stay small and import jaxnav as installed."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxnav"


def layer_order() -> dict[str, int]:
    """Each top-level part of the package and its layer's rank, from the line after
    ``<!-- layers -->`` in docs/architecture.md (``a → b, c → d``: lowest first)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    line = re.search(r"<!-- layers -->\n`([^`]+)`", text).group(1)
    return {name.strip(): rank for rank, group in enumerate(line.split("→")) for name in group.split(",")}


def imported_parts(path: Path, package: Path = PACKAGE) -> list[tuple[int, str]]:
    """(line, top-level part of jaxnav) of every jaxnav import in a module, function bodies included."""
    rel = path.relative_to(package).with_suffix("").parts
    here = list(rel[:-1])  # the package the module is in
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                names = [base + node.module.split(".")] if node.module else [base + [a.name] for a in node.names]
            elif node.module and node.module.split(".")[0] == "jaxnav":
                names = [node.module.split(".")[1:]] if "." in node.module else [[a.name] for a in node.names]
            else:
                continue
        elif isinstance(node, ast.Import):
            names = [a.name.split(".")[1:] for a in node.names if a.name.startswith("jaxnav.")]
        else:
            continue
        out += [(node.lineno, n[0]) for n in names if n]
    return out


def module_part(path: Path) -> str:
    rel = path.relative_to(PACKAGE).with_suffix("").parts
    return rel[0]


def test_every_part_of_the_package_has_a_layer():
    order = layer_order()
    parts = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    parts |= {p.stem for p in PACKAGE.glob("*.py") if p.stem not in ("__init__", "__main__")}
    assert parts - set(order) == set(), f"place these in docs/architecture.md's layer line: {parts - set(order)}"


def test_imports_only_point_down():
    order = layer_order()
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        me = module_part(path)
        if me not in order:  # the package's own __init__ and __main__ gather everything
            continue
        for line, part in imported_parts(path):
            if part in order and order[part] > order[me]:
                bad.append(f"{path.relative_to(ROOT)}:{line}: {me} imports {part}, a layer above it")
    assert bad == [], "\n".join(bad)


def test_the_walker_sees_imports_inside_functions(tmp_path):
    """The check itself: a function-level relative import is found (as the adaptive filters'
    smoothers once were), and so are absolute ones."""
    pkg = tmp_path / "jaxnav"
    (pkg / "filters").mkdir(parents=True)
    probe = pkg / "filters" / "probe.py"
    probe.write_text("from ..core import x\n\ndef f():\n    from ..smoothers.rts import rts\n    import jaxnav.process\n")
    assert imported_parts(probe, pkg) == [(1, "core"), (4, "smoothers"), (5, "process")]


def test_benchmark_scripts_are_small_and_leave_sys_path_alone():
    long, edits = [], []
    for path in sorted((ROOT / "benchmarks").glob("*.py")):
        text = path.read_text()
        if text.count("\n") > 300:
            long.append(f"{path.name}: {text.count(chr(10))} lines")
        if re.search(r"sys\.path\.(insert|append|extend)|sys\.path\s*(\+?=|\[)", text):
            edits.append(path.name)
    assert long == [], f"over 300 lines (move shared pieces to _common.py or a private helper): {long}"
    assert edits == [], f"sys.path edited in {edits} (a script's own folder is already on it)"


def test_stale_results_compare_definitions_not_text():
    """benchmarks/stale.py's comparison: docstrings, comments, layout, imports and added
    definitions leave a module's code unchanged; a changed body or a removed definition does not."""
    import importlib
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))  # the test imports the script (scripts themselves may not)
    try:
        stale = importlib.import_module("stale")
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    old = stale.definitions('"""Doc."""\nimport a\nK = 1\n\ndef f(x):\n    """f."""\n    return x + K\n\n'
                            'class C:\n    n = 2\n    def g(self):\n        return 1\n')
    same = stale.definitions('import b  # moved\nK = 1\n\n\ndef f(x):  # a comment\n    return (x\n            + K)\n\n'
                             'def h():\n    return 0\n\nclass C:\n    """Doc."""\n    n = 2\n    m = 3\n'
                             '    def g(self):\n        return 1\n')
    assert all(same.get(k) == v for k, v in old.items())
    changed = stale.definitions('K = 1\n\ndef f(x):\n    return x - K\n\nclass C:\n    n = 2\n')
    assert [k for k, v in old.items() if changed.get(k) != v] == ["f", "C.g"]


def test_importing_jaxnav_leaves_the_optimizers_and_scipy_unloaded():
    """`import jaxnav` is paid by every command, worker process and notebook kernel: the
    optimizers and scipy's modules are imported by the functions that use them."""
    import subprocess
    import sys

    heavy = ("optax", "optimistix", "scipy.optimize", "scipy.stats", "scipy.signal")
    code = f"import sys, jaxnav; print([m for m in {heavy!r} if m in sys.modules])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
