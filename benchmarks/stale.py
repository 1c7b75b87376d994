"""Which committed results would come out differently today: each results JSON against the
code that produced it.

    python benchmarks/stale.py [--write]

A result's producing code is its script (``benchmarks/<folder>.py``) and everything it imports
from the checkout, followed through the benchmarks' helper modules and jaxnav's own modules
(``import jaxnav as jn`` counts the modules of the names used, ``jn.ukf`` → jaxnav.filters.gaussian).
A result is measured at the commit its ``machine`` block records, or, for results from before
commits were recorded, the commit that brought the result file (results were committed with the
code that wrote them; the first commit that did: a later one may only have replotted it); a
result judged from other results files of its folder (a ``sources`` list) is as old as the
oldest of them. It is **stale** when a definition (a function, a method, a class's
other statements, a module-level assignment) of a file it depends on changed or went away
between that commit and HEAD, renames followed; docstrings, comments, layout, imports and
definitions added since do not count. The table names those files. The check is per
definition of every file in the import closure, not of what a run calls, so it errs on the
side of stale. ``--write`` also writes ``benchmarks/results/STALE.md``.
"""

from __future__ import annotations

import argparse
import ast
import functools
import json
import subprocess
from pathlib import Path

from _common import RESULTS

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout


def _module_file(parts: list[str]) -> Path | None:
    base = ROOT.joinpath(*parts)
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _exports(init: Path) -> dict[str, list[str]]:
    """Names a package's __init__ re-exports, and the module each comes from."""
    out = {}
    for node in ast.parse(init.read_text()).body:
        if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module:
            for a in node.names:
                out[a.asname or a.name] = ["jaxnav"] + node.module.split(".")
    return out


@functools.lru_cache(maxsize=None)
def imports(path: Path) -> set[Path]:
    """The checkout's files ``path`` imports directly (jaxnav modules and benchmark helpers)."""
    tree = ast.parse(path.read_text())
    here = list(path.relative_to(ROOT).with_suffix("").parts[:-1])
    top = _exports(ROOT / "jaxnav" / "__init__.py")
    aliases, found = set(), set()
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "jaxnav":
                    aliases.add(a.asname or "jaxnav")
                elif a.name.startswith("jaxnav."):
                    targets.append(a.name.split("."))
                elif (BENCH / f"{a.name}.py").exists():
                    targets.append(["benchmarks", a.name])
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                mod = here[:len(here) - node.level + 1] + (node.module.split(".") if node.module else [])
            elif node.module and node.module.split(".")[0] == "jaxnav":
                mod = node.module.split(".")
            elif node.module and (BENCH / f"{node.module}.py").exists():
                mod = ["benchmarks", node.module]
            else:
                continue
            for a in node.names:
                if mod == ["jaxnav"]:
                    targets.append(top.get(a.name, ["jaxnav", a.name]))
                else:
                    targets += [mod + [a.name], mod]
        for t in targets:
            f = _module_file(t)
            if f is not None and f != ROOT / "jaxnav" / "__init__.py":
                found.add(f)
    for node in ast.walk(tree):  # jn.ukf → the module that defines ukf
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            f = _module_file(top.get(node.attr, ["jaxnav", node.attr]))
            if f is not None and f != ROOT / "jaxnav" / "__init__.py":
                found.add(f)
    return found


def producing_code(script: Path) -> set[Path]:
    """The script and everything it imports from the checkout, transitively."""
    seen, todo = set(), [script]
    while todo:
        f = todo.pop()
        if f in seen:
            continue
        seen.add(f)
        todo += [g for g in imports(f) if g not in seen]
    return seen


def measured_at(machine: dict | None, path: Path) -> tuple[str, str]:
    """(commit, how it is known) of a result: the one its machine block records, else the commit
    that brought the result file (results were committed with the code that wrote them)."""
    if machine and machine.get("commit") not in (None, "unknown"):
        c = machine["commit"].removesuffix("-dirty")
        return c, "recorded" + (", with uncommitted changes" if machine["commit"].endswith("-dirty") else "")
    # the first commit that brought it: a later one may only have replotted it
    added = git("log", "--diff-filter=A", "--format=%h", "--", str(path.relative_to(ROOT))).split()
    return (added[-1], "the commit that brought the file") if added else ("HEAD", "not committed yet")


def measured(data: dict, path: Path) -> tuple[str, str]:
    """measured_at for a result; one judged from other results files of its folder (its
    ``sources``, file stems) is as old as the oldest of them."""
    if not data.get("sources"):
        return measured_at(data.get("machine") if isinstance(data.get("machine"), dict) else None, path)
    found = []
    for stem in data["sources"]:
        src = path.parent / f"{stem}.json"
        c, how = measured(json.loads(src.read_text()), src)
        found.append((int(git("show", "-s", "--format=%ct", c).strip() or 0), c, f"{how}, of {stem}.json"))
    return min(found)[1:]


def _strip(node):
    """The node without docstrings (in place)."""
    for n in ast.walk(node):
        body = getattr(n, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and \
                isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            n.body = body[1:] or [ast.Pass()]
    return node


def definitions(text: str) -> dict[str, str]:
    """A module's code by definition: each top-level function, each method of each class and
    each class's other statements, each top-level statement by the names it assigns, as a dump
    without docstrings, comments or layout. Imports are left out (moving a module is not a
    change of what it computes; the moved module is compared under its new name)."""
    out = {}
    for node in ast.parse(text).body:
        if isinstance(node, (ast.Import, ast.ImportFrom)) or (isinstance(node, ast.Expr) and isinstance(
                getattr(node, "value", None), ast.Constant)) or _assigned(node) == "__all__":
            continue
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out[node.name] = ast.dump(_strip(node))
        elif isinstance(node, ast.ClassDef):
            out[node.name] = ast.dump(ast.Tuple([*node.bases, *node.decorator_list], ast.Load()))
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    out[f"{node.name}.{item.name}"] = ast.dump(_strip(item))
                elif not (isinstance(item, ast.Expr) and isinstance(getattr(item, "value", None), ast.Constant)):
                    out[f"{node.name}.{_assigned(item)}"] = ast.dump(item)
        else:
            out[_assigned(node)] = ast.dump(node)
    return out


def _assigned(node) -> str:
    """The names a statement assigns (its first line if none), as a key."""
    names = sorted(n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store))
    return ",".join(names) or ast.unparse(node).split("\n")[0][:60]


@functools.lru_cache(maxsize=None)
def _definitions_now(path: Path) -> dict[str, str]:
    return definitions(path.read_text())


@functools.lru_cache(maxsize=None)
def _definitions_at(commit: str, path: str) -> dict[str, str]:
    """A file's definitions at a commit (results share commits and files: read each once)."""
    return definitions(git("show", f"{commit}:{path}"))


def changed_since(commit: str, files: set[Path]) -> dict[str, list[str]]:
    """Of ``files`` (as they are now), those in which a definition that existed at ``commit``
    changed or went away (renames followed; docstrings, comments, layout and imports aside). A
    definition added since, which nothing measured then could call, does not count, nor does one
    moved unchanged to another of ``files``."""
    old_path = {}
    for line in git("diff", "-M", "--name-status", commit, "HEAD").splitlines():
        kind, *paths = line.split("\t")
        old_path[paths[-1]] = paths[0] if kind != "A" else None
    now = {f.relative_to(ROOT).as_posix(): _definitions_now(f) for f in files}
    anywhere = {(name, code) for defs in now.values() for name, code in defs.items()}
    out = {}
    for rel in sorted(now):
        if old_path.get(rel) is None:  # unchanged, or new since
            continue
        before = _definitions_at(commit, old_path[rel])
        gone = [name for name, code in before.items() if now[rel].get(name) != code and (name, code) not in anywhere]
        if gone:
            out[rel] = gone
    return out


def table() -> list[dict]:
    rows = []
    for path in sorted(RESULTS.glob("*/*.json")):
        if path.name == "wall.json":
            continue
        script = BENCH / f"{path.parent.name}.py"
        if not script.exists():
            continue
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError:
            data = {}
        data = data if isinstance(data, dict) else {}
        machine = data.get("machine") if isinstance(data.get("machine"), dict) else None
        c, how = measured(data, path)
        files = changed_since(c, producing_code(script))
        rows.append({"result": path.relative_to(RESULTS).as_posix(), "script": script.name, "commit": c, "how": how,
                     "date": (machine or {}).get("date", "not recorded"), "changed": files})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="also write benchmarks/results/STALE.md")
    a = ap.parse_args(argv)
    rows = table()
    stale = [r for r in rows if r["changed"]]
    lines = ["# Results whose producing code changed since they were measured", "",
             f"Written by `benchmarks/stale.py` at commit {git('rev-parse', '--short=12', 'HEAD').strip()}: "
             f"{len(stale)} of {len(rows)} results are stale.", "",
             "| result | measured | at commit | changed since: file (definitions) |", "|---|---|---|---|"]
    for r in rows:
        what = "; ".join(f"`{f}` ({', '.join(names)})" for f, names in r["changed"].items()) or "nothing (current)"
        lines.append(f"| `{r['result']}` | {r['date']} | {r['commit']} ({r['how']}) | {what} |")
    print("\n".join(lines))
    if a.write:
        (RESULTS / "STALE.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
