"""Sphinx configuration: the API reference (autodoc + napoleon) and the Markdown docs (MyST).

Build with warnings as errors (``tests/test_docs_build.py`` does)::

    python3 -m sphinx -W --keep-going -b html docs docs/_build/html
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import pldem  # noqa: E402

project = "pldem"
author = "pldem developers"
release = version = pldem.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "api/generated"]
root_doc = "index"

# numpydoc-style docstrings, read by napoleon
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
# types as text: the words of "[n, dim] float" are not cross-references
napoleon_use_param = False
napoleon_use_keyword = False
# the members each module defines (a name re-exported from another module is documented there)
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
# the docstrings give each type in words ("ndarray, shape [n, dim]"); the annotations
# (NDArray[np.float64] spelt out) would repeat them, longer
autodoc_typehints = "none"
autosummary_generate = False

myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

html_theme = "alabaster"
html_title = f"pldem {release}"

# A type such as "ndarray, shape [dim, dim]" in an Attributes section is read as
# cross-references; "dim" is an attribute of several classes, and an ambiguous reference
# in a type is not a fault of the docstring.
suppress_warnings = ["ref.python"]
