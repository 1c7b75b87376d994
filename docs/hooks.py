"""mkdocs hook: the top-level API page lists ``jaxnav.__all__``, generated from the package itself.

Each name links to where it is defined (an autorefs cross-reference, so a name the site does not
document fails ``mkdocs build --strict``), with the first line of its docstring.
"""

import inspect
import re

MARKER = "<!-- jaxnav.__all__ -->"


def _table() -> str:
    import jaxnav

    rows = ["| name | what it is |", "|---|---|"]
    for name in sorted(jaxnav.__all__, key=str.lower):
        obj = getattr(jaxnav, name)
        module = getattr(obj, "__module__", None) or ""
        target = f"{module}.{getattr(obj, '__qualname__', name)}" if module.startswith("jaxnav") else f"jaxnav.{name}"
        doc = (inspect.getdoc(obj) or "").split("\n\n")[0].replace("\n", " ")
        doc = re.sub(r":\w+:`~?([\w.]+)`", lambda m: f"`{m.group(1).rsplit('.', 1)[-1]}`", doc)  # roles as code
        doc = doc.replace("|", "\\|").split(". ")[0].rstrip(".")
        rows.append(f"| [`{name}`][{target}] | {doc} |")
    return "\n".join(rows)


def on_page_markdown(markdown: str, page, **kwargs) -> str:
    return markdown.replace(MARKER, _table()) if MARKER in markdown else markdown
