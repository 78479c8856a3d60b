"""Sphinx configuration of the robust-mpc documentation site.

Build (as the tests do, warnings are errors)::

    sphinx-build -W -b html docs docs/_build/html

The pages are Markdown (myst-parser); the API reference comes from the numpy-style
docstrings (autodoc + napoleon). Nothing is downloaded: no intersphinx, no remote assets.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")

from robust_mpc import __version__  # noqa: E402

project = "robust-mpc"
author = "robust-mpc developers"
copyright = "robust-mpc developers, BSD-3-Clause"
version = release = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "figures/**/*.json"]

# Markdown: "[text](page.md#a-heading)" links and GitHub-style anchors
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]

# numpy-style docstrings, as the style guide asks
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True  # "Attributes" as fields: no duplicate of the dataclass fields
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_preserve_defaults = True
# annotations such as "np.ndarray | None" are strings (from __future__ import annotations)
# that Sphinx cannot always resolve: they are rendered as written, and unresolvable
# cross-references are not errors
nitpicky = False
# napoleon turns "Attributes" sections into fields whose names (t, x, y, Nu, ...) are
# resolved as Python cross-references; many classes share such names, so a name can have
# several targets. That ambiguity is harmless (the text is rendered either way) and cannot
# be fixed from the docs without rewriting every docstring.
suppress_warnings = ["ref.python"]

html_theme = "alabaster"
html_title = f"robust-mpc {__version__}"
html_static_path: list[str] = []
html_theme_options = {
    "description": "EPSAC and Robust EPSAC MPC on CasADi; COMAN walking",
    "fixed_sidebar": True,
}


_NOT_A_PARAMETER = re.compile(r"^:param ((?:[^:]|:[a-z]+:`)*\s(?:[^:]|:[a-z]+:`)*):\s*$")


def _paragraphs_after_parameters(app, what, name, obj, options, lines):
    """Some numpy docstrings continue with a paragraph right after their Parameters
    section (no "Notes" heading): napoleon reads its lines as more parameters
    (``:param Use :meth:`x` for ...:``). Turn such lines (a "name" with spaces) back into
    a paragraph, after a blank line. Runs after napoleon."""
    out: list[str] = []
    in_text = False
    for line in lines:
        m = _NOT_A_PARAMETER.match(line)
        if m and " " in m.group(1).strip():
            if not in_text:
                out.append("")
                in_text = True
            out.append(m.group(1).strip())
            continue
        if in_text and line.strip():
            out.append("")
        in_text = False
        out.append(line)
    lines[:] = out


def setup(app):
    app.connect("autodoc-process-docstring", _paragraphs_after_parameters, priority=600)
