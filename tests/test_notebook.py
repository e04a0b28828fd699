"""examples/quickstart.ipynb runs from top to bottom (nbclient, its own kernel, in a folder of its
own), and the copy in the repository is saved with its outputs, which the docs site renders
without executing it (docs/conf.py: nb_execution_mode = "off")."""
from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "quickstart.ipynb"


def test_the_saved_notebook_holds_its_outputs():
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code and [cell.execution_count for cell in code] == list(range(1, len(code) + 1))
    assert all(cell.outputs for cell in code if not cell.source.rstrip().endswith("ds.close()"))
    images = [o for cell in code for o in cell.outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2                     # the hand path and M0's rate, then the two plants
    assert not any(o.output_type == "error" for cell in code for o in cell.outputs)


@pytest.mark.slow
def test_the_notebook_runs(tmp_path):
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(notebook, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not any(o.output_type == "error" for o in outputs)
    assert (tmp_path / "results" / "quickstart" / "summary.json").is_file()
    assert (tmp_path / "results" / "quickstart_arm26" / "summary.json").is_file()
