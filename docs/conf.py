"""Sphinx configuration of dom's documentation: ``make docs`` builds it into ``docs/_build/html``.

Built with warnings as errors (``sphinx-build -W --keep-going``), so a broken reference, a page outside every
toctree or a docstring that does not parse fails the build. Nothing is fetched at build time (no intersphinx).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).parent / "_ext"))

project = "dom"
author = "dom contributors"
copyright = "dom contributors, BSD 3-Clause"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "tool_docstrings",  # docs/_ext: the Tools page from the tools' docstrings
    "model_manifest",  # docs/_ext: the Perception page's table of models/perception/manifest.json
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# docs/ also holds the tools' artifacts (studies' table.md, figures); only the pages are documents.
exclude_patterns = [
    "_build",
    "_ext",
    "study_*",
    "perception_equal_fixed_pixels",
    "rl/eval_*",
    "surface_error",
    "tasks",
]
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"show-inheritance": True}  # api.md names :members: where it wants them
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# "Attributes:" as fields of the class, so that a property documented on its own is not described twice
napoleon_use_ivar = True
html_theme = "alabaster"
html_title = "dom"
html_static_path: list[str] = []
