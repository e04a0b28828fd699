"""A ``.nblink`` source: one line, the path of a notebook outside docs/ (relative to docs/), which
myst-nb reads through ``nb_custom_formats`` in conf.py.

Sphinx only reads documents under its source folder, and examples/quickstart.ipynb lives beside
the code where users find it; a copy in docs/ would drift. The link renders the notebook itself,
with the outputs it was saved with (conf.py's ``nb_execution_mode = "off"``).
"""
from __future__ import annotations

from pathlib import Path

import nbformat

DOCS = Path(__file__).resolve().parents[1]


def target(text: str) -> Path:
    """The notebook a link's text names."""
    (line,) = [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("#")]
    return (DOCS / line).resolve()


def read(text: str) -> nbformat.NotebookNode:
    """myst-nb's reader for a ``.nblink``: the named notebook, as nbformat 4."""
    notebook = nbformat.reads(target(text).read_text(encoding="utf-8"), as_version=4)
    # a notebook saved without a kernel's metadata is still Python (myst-nb picks its lexer here)
    notebook.metadata.setdefault("language_info", {"name": "python", "pygments_lexer": "ipython3"})
    return notebook
