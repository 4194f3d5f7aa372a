"""``{tool-docstrings}``: each ``tools/*.py``'s module docstring, read with :mod:`ast` (nothing is imported, so the
build runs no tool and loads no simulator), rendered as reStructuredText under a rubric naming the tool. The Tools
page's reference is thereby the tools' own text: change a tool's docstring and the page follows."""

from __future__ import annotations

import ast
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective

ROOT = Path(__file__).resolve().parents[2]


def tool_docstrings(root: Path = ROOT) -> list[tuple[str, str]]:
    """``(tools/<name>.py, docstring)`` of every tool in ``root/tools``, sorted; a tool without one is named with
    an empty text."""
    found = []
    for path in sorted((root / "tools").glob("*.py")):
        docstring = ast.get_docstring(ast.parse(path.read_text(), str(path))) or ""
        found.append((f"tools/{path.name}", docstring))
    return found


class ToolDocstrings(SphinxDirective):
    has_content = False

    def run(self) -> list[nodes.Node]:
        container = nodes.container()
        for name, docstring in tool_docstrings():
            source = str(ROOT / name)
            self.env.note_dependency(source)
            lines = [f".. rubric:: ``{name}``", ""] + (docstring.splitlines() or ["(no docstring)"]) + [""]
            self.state.nested_parse(StringList(lines, source=source), self.content_offset, container)
        return [container]


def setup(app):
    app.add_directive("tool-docstrings", ToolDocstrings)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
