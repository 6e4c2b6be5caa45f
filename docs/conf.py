"""Sphinx configuration of the sb3-davnav documentation (``make docs``; ``make test`` builds
it with warnings as errors, so a broken reference or a stale autodoc target fails)."""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))  # this checkout's package, whichever one is installed

from sb3_davnav import __version__  # noqa: E402

project = "sb3-davnav"
author = "the sb3-davnav authors"
copyright = "2026, the sb3-davnav authors"  # Sphinx reads this name
release = version = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "cli_reference",
    "api_coverage",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
# Not pages of the site: the build, the benchmark's per-run summaries (each run's own
# results.md, read by the reports), the soak logs and scripts beside the reports.
exclude_patterns = [
    "_build",
    "results/runs",
    "ablations/*-runs",
    "diagnostics",
    "Thumbs.db",
    ".DS_Store",
]

myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 4  # [text](#a-heading) links, as GitHub makes them

html_theme = "furo"
html_title = f"sb3-davnav {release}"

autodoc_typehints = "description"
autodoc_member_order = "bysource"
# Only this package's own docstrings: a method that has none (Gymnasium's step and reset,
# SB3's forward...) is documented where it is defined, not copied here.
autodoc_inherit_docstrings = False
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
