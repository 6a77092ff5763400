"""Sphinx configuration of the handover_drake documentation (``make docs``).

Built offline: no intersphinx, no remote images; warnings are errors (``-W``). The pages
under ``reference/``, ``results.md`` and ``benchmarks.md`` are written by ``tools/``
(``make docs`` runs them first); the diagram SVGs are drawn by the ``handover_docs``
extension (``_ext/handover_docs.py``) when the build starts.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))  # tools/ and benchmarks/ for the {value} role

from handover_drake import __version__  # noqa: E402

project = "handover_drake"
author = "handover_drake contributors"
copyright = "the handover_drake contributors, MIT licence"
release = version = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinxarg.ext",
    "handover_docs",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "results/*.json", "README.md"]
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# Offline: no MathJax (it would come from a CDN); the pages write their symbols in Unicode.
html_theme = "furo"
html_title = f"handover_drake {release}"
html_static_path = []
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
autodoc_mock_imports = []
napoleon_google_docstring = False
# Attributes sections as field lists (not attribute entries autodoc would repeat).
napoleon_use_ivar = True
suppress_warnings = ["myst.header"]
