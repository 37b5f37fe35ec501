"""Sphinx configuration of the towcable site: Furo, MyST Markdown pages, autodoc, offline MathJax.

Built by ``towcable docs`` (``towcable/docs.py``) with warnings as errors; nothing is fetched
at build time (no intersphinx) and the pages load no script or style from the network.
"""
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))  # the packages, also without an installed checkout

project = "towcable"
author = "the towcable developers"
copyright = "the towcable developers"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "sphinx-mathjax-offline",  # MathJax from the package, copied into _static: no CDN
    "towcable_docs",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = [
    "_build", "_generated", "results/**.md", "**/README.md", "Thumbs.db", ".DS_Store",
]

# MyST: $...$ and $$...$$ math, amsmath environments, ::: fences, definition lists, and
# anchors on headings to level 4 so that [text](page.md#section) links resolve (and a broken one warns).
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 4
myst_dmath_double_inline = True

# The docstrings are reST with single backticks as code; the two with numpy-style sections go through
# napoleon's NumpyDocstring in towcable_docs (sphinx.ext.napoleon itself would also rewrite every
# "#: text: more" attribute comment as "type: description").
default_role = "literal"
autodoc_default_options = {"show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_inherit_docstrings = False  # the project's docstrings only (Gymnasium's own are not reST-clean)
autodoc_mock_imports = ["ray"]  # agents.rllib: RLlib lives in its own environment (the rllib extra)

# Cross-references that cannot resolve without intersphinx (numpy, gymnasium, ...) would be
# hundreds of nitpicks: off; MyST's broken-link warnings (myst.xref_missing) stay on.
nitpicky = False
suppress_warnings = []
# Docstrings shown as plain text (towcable_docs): their reST cannot parse and their files are frozen.
# towcable_env.files.csv_text: "one ``\n`` per line" in a non-raw string is a line break inside a literal.
towcable_docstrings_as_text = ["towcable_env.files.csv_text"]

html_theme = "furo"
html_title = "towcable"
html_static_path = []
html_show_sourcelink = False
