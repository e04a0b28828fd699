"""Sphinx configuration of the cosim docs site (built by .ci/run; the `docs` extra installs it).

    pip install -e '.[docs]' && sphinx-build -W --keep-going -n -b html docs docs/_build/html

Why Sphinx with MyST (myst-parser, myst-nb) rather than MkDocs with mkdocstrings: the guides are
already markdown (tables, fenced code), which MyST reads unchanged; autodoc takes the API
reference from the docstrings of the checkout's packages; myst-nb renders
examples/quickstart.ipynb with its saved outputs and without running it
(``nb_execution_mode = "off"``: .ci/run executes the notebook itself, the docs build stays fast
and offline); and ``-W -n`` turns every broken cross-reference, internal link or toctree entry
into an error, which is the internal link check. ``linkcheck`` is not run: it would go to the
internet.
"""
from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))  # nblink: the notebook reader below
sys.path.insert(0, str(ROOT))  # autodoc imports the checkout's cosim and brain even without an install

import nblink  # noqa: E402

project = "cosim"
author = "The cosim developers"
copyright = "2026, The cosim developers"
release = version = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]

extensions = [
    "myst_nb",  # MyST markdown (myst-parser) and notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]
root_doc = "index"
exclude_patterns = ["_build", "_ext", "Thumbs.db", ".DS_Store"]

# --- MyST ------------------------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3  # links to a guide's sections: [text](cosim.md#checkpoints-and-resume)
# The guides name repository files (`cosim/core/record.py`) as inline code, not links: Sphinx can
# only link documents under docs/, and the site has no repository URL to point at.

# --- notebooks (myst-nb) ---------------------------------------------------------------------------
nb_execution_mode = "off"
nb_custom_formats = {".nblink": "nblink.read"}
#: examples/quickstart.ipynb, rendered through docs/quickstart.nblink; while the notebook does not
#: exist the page and its toctree entry are left out, so the site builds either way.
QUICKSTART = nblink.target((DOCS / "quickstart.nblink").read_text(encoding="utf-8"))
if not QUICKSTART.exists():
    exclude_patterns.append("quickstart.nblink")


def _drop_missing_quickstart(app, docname: str, source: list[str]) -> None:
    if docname == "index" and not QUICKSTART.exists():
        source[0] = re.sub(r"^quickstart\n", "", source[0], flags=re.MULTILINE)
    if docname == "quickstart":
        app.env.note_dependency(str(QUICKSTART))  # an edited notebook rebuilds the page


def setup(app):
    app.connect("source-read", _drop_missing_quickstart)


# --- autodoc ---------------------------------------------------------------------------------------
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_google_docstring = False
napoleon_numpy_docstring = True
# -n (nitpicky): cross-references to types of other libraries cannot resolve without intersphinx,
# which needs the internet; those, and only those, are ignored.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(np|numpy|numpy\.typing|pd|pandas|xr|xarray|h5py|fmpy|control|matplotlib|dask)(\..*)?"),
    (r"py:.*", r"(NDArray|ArrayLike|DTypeLike|Path|PathLike|os\.PathLike|pathlib\.Path)"),
]

# --- HTML ------------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"cosim {release}"
html_static_path: list[str] = []
