"""``model-manifest``: ``models/perception/manifest.json`` as a table, generated at build time, so the Perception
page lists every committed model with its config, inputs, training command and held-out measurements as the
manifest (which the tests check against the files) says them."""

from __future__ import annotations

import json
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective

ROOT = Path(__file__).resolve().parents[2]
MANIFEST = ROOT / "models" / "perception" / "manifest.json"
TASKS = (("slit_open", "A"), ("square_grab", "B"), ("letter_shape", "C"))


def held_out(entry: dict) -> str:
    """``A 7.88 / 0.70 / 2.78; B ...``: drift (mm) / PCK@10 / jitter (mm) per task that has measurements."""
    parts = []
    for task, letter in TASKS:
        measured = entry.get("tasks", {}).get(task, {}).get("held_out")
        if measured:
            parts.append(f"{letter} {measured.get('drift_mm', '-')} / {measured.get('pck_10mm', '-')} / "
                         f"{measured.get('jitter_mm', '-')}")
    return "; ".join(parts) or "-"


def manifest_table(manifest: dict) -> list[str]:
    """reStructuredText lines of a list-table, one row per model."""
    lines = [".. list-table::", "   :header-rows: 1", "   :widths: 18 22 14 28 18", "",
             "   * - model", "     - config", "     - input", "     - held-out drift (mm) / PCK\\@10 / jitter (mm)",
             "     - trained"]
    for name, entry in manifest["models"].items():
        inputs = entry.get("input", {})
        tasks = ", ".join(letter for task, letter in TASKS if task in entry.get("tasks", {}))
        cells = [f"``{name}`` ({tasks})", f"``{entry.get('config', '')}``",
                 f"{inputs.get('sampling', '-')}, {inputs.get('points', '-')} points, "
                 f"{inputs.get('resamples', '-')} reading(s)", held_out(entry),
                 entry.get("trained", "-").replace("*", "\\*")]
        lines += [f"   * - {cells[0]}"] + [f"     - {cell}" for cell in cells[1:]]
    return lines


class ModelManifest(SphinxDirective):
    has_content = False

    def run(self) -> list[nodes.Node]:
        self.env.note_dependency(str(MANIFEST))
        container = nodes.container()
        lines = manifest_table(json.loads(MANIFEST.read_text()))
        self.state.nested_parse(StringList(lines, source=str(MANIFEST)), self.content_offset, container)
        return [container]


def setup(app):
    app.add_directive("model-manifest", ModelManifest)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
