"""Griffe extension for the docs build: the docstrings' Sphinx roles as mkdocstrings cross-references.

The docstrings write ``:class:`~jaxnav.FilterResult``` (readable in ``help()``); mkdocstrings
renders Markdown. Each role becomes an autorefs link to the object it names: a full path as
written; a short name in the enclosing scopes, then in ``jaxnav``. A full ``jaxnav.`` path that
names nothing, or a link whose target the site does not document, fails ``mkdocs build
--strict``; a short name found nowhere, or a private one, stays inline code.
"""

import re

import griffe

ROLE = re.compile(r":(?:class|func|meth|mod|attr|data|exc|obj):`(~?)([\w.]+)`")


def _resolve(pkg: griffe.Module, obj: griffe.Object, name: str) -> str | None:
    """The full path of ``name`` as seen from ``obj``, or None."""
    if name == pkg.name or name.startswith(pkg.name + "."):
        candidates = [name]
    else:
        candidates = [f"{scope.path}.{name}" for scope in (obj, *_parents(obj))] + [f"{pkg.name}.{name}"]
    for path in candidates:
        try:
            if path == pkg.name:
                return path
            member = pkg[path.removeprefix(pkg.name + ".")]
            # an imported name links to where it is defined (and documented)
            return member.final_target.path if member.is_alias else member.path
        except Exception:  # not a member, or an alias to something outside the package
            continue
    return None


def _parents(obj: griffe.Object):
    while obj.parent is not None:
        obj = obj.parent
        yield obj


class SphinxRoles(griffe.Extension):
    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:
        for obj in _walk(pkg):
            if obj.docstring is None:
                continue

            def link(m: re.Match) -> str:
                short, name = m.group(1), m.group(2)
                shown = name.rsplit(".", 1)[-1] if short else name
                target = _resolve(pkg, obj, name)
                if target is None and name.startswith(pkg.name + "."):
                    griffe.logger.warning(f"{obj.path}: {m.group(0)} names nothing in the package")
                if target and any(part.startswith("_") for part in target.split(".")):
                    target = None  # private helpers are not on the site
                return f"[`{shown}`][{target}]" if target else f"`{shown}`"

            obj.docstring.value = ROLE.sub(link, obj.docstring.value)


def _walk(obj: griffe.Object):
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member)
