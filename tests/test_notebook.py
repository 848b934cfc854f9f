"""The tutorial notebook (analysis/walkthrough.ipynb) runs top to bottom, headless, tells the
paper's Scenario 2 result, and is committed with outputs small enough for git
(analysis/notebook_outputs.py writes it so)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "analysis" / "walkthrough.ipynb"


def _outputs_module():
    spec = importlib.util.spec_from_file_location("notebook_outputs",
                                                  ROOT / "analysis" / "notebook_outputs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _text(cell) -> str:
    return "".join(o.get("text", "") + o.get("data", {}).get("text/plain", "")
                   for o in cell.outputs)


def test_committed_notebook_is_small_and_without_the_player():
    pytest.importorskip("nbformat")
    assert _outputs_module().small_enough(NOTEBOOK) == []


@pytest.mark.slow
def test_walkthrough_notebook_executes(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(notebook, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert not [o for cell in code for o in cell.outputs if o.output_type == "error"]
    text = "\n".join(_text(cell) for cell in code)
    assert "quad     stopped by limits.max_attitude_deg" in text      # the Quad loses the wall
    assert "quad-io  completed" in text and text.count("reaches the wall at t = ") == 2
    assert "verdict passed" in text and "did you mean 'phi'" in text
    tip = next(line for line in text.splitlines() if line.startswith("tip by Pinocchio"))
    assert float(tip.rsplit("difference ", 1)[1].removesuffix(" m")) < 1e-9   # Pinocchio's FK
    pictures = [o for cell in code for o in cell.outputs if "image/png" in o.get("data", {})]
    assert len(pictures) == 3                        # the map, the contact run, the Bode plot
    last = code[-1].outputs[0]
    assert "text/html" in last["data"] and "<iframe srcdoc=" in last["data"]["text/html"]
    _outputs_module().reduce_outputs(notebook)       # what the committed file keeps
    assert not code[-1].outputs
