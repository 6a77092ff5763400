"""The notebooks run top to bottom (executed with nbclient), so they cannot rot."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def _execute(name: str) -> str:
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOKS)}}).execute()
    text = []
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                text.append(out["text"])
            elif out.get("output_type") in ("display_data", "execute_result"):
                text.append(" ".join(out.get("data", {})))
    return "\n".join(text)


def test_learn_and_evaluate_notebook():
    out = _execute("01_learn_and_evaluate.ipynb")
    m1 = [float(x) for x in re.findall(r"(?:train|test) ?: M1 = ([0-9.]+)", out)]
    assert len(m1) == 2 and all(v < 0.05 for v in m1)
    assert "(< 0: stable)" in out
    assert out.count("image/png") >= 3
    assert "ratio" in out


def test_handover_diagram_notebook():
    out = _execute("02_handover_diagram.ipynb")
    assert "image/svg+xml" in out and "cannot draw the diagram" not in out  # Graphviz is there
    assert out.count("success=") == 2  # both cases ran to an outcome
    assert re.search(r"moving +success=True", out)
    assert "image/png" in out


@pytest.mark.parametrize("name", ["01_learn_and_evaluate.ipynb", "02_handover_diagram.ipynb"])
def test_notebooks_are_stored_without_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")
