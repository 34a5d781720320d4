"""Execute the notebooks in quick mode (CASADI_UAV_NOTEBOOK_QUICK=1) with nbclient."""

from __future__ import annotations

import os

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            "notebooks")
NOTEBOOKS = ("joint_vs_sca.ipynb", "reproduce_figures.ipynb", "full_vs_half_duplex.ipynb",
             "flying_without_future_csi.ipynb")
#: Generous cap per cell in quick mode, s (a hang fails the test instead of blocking CI).
CELL_TIMEOUT_S = 300


def _execute(name: str, monkeypatch) -> nbformat.NotebookNode:
    pytest.importorskip("casadi_uav.joint")
    pytest.importorskip("casadi_uav.sca")
    monkeypatch.setenv("CASADI_UAV_NOTEBOOK_QUICK", "1")
    nb = nbformat.read(os.path.join(NOTEBOOK_DIR, name), as_version=4)
    client = nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT_S, kernel_name="python3",
                                     resources={"metadata": {"path": NOTEBOOK_DIR}})
    client.execute()
    return nb


def _outputs(nb) -> list:
    return [out for cell in nb.cells if cell.cell_type == "code" for out in cell.outputs]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_has_a_parameters_cell_first(name):
    nb = nbformat.read(os.path.join(NOTEBOOK_DIR, name), as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert "parameters" in code[0].metadata.get("tags", [])
    assert "CASADI_UAV_NOTEBOOK_QUICK" in code[0].source


@pytest.mark.slow
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_in_quick_mode(name, monkeypatch):
    nb = _execute(name, monkeypatch)
    outputs = _outputs(nb)
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if o.output_type == "display_data" and "image/png" in o.data]
    assert len(images) >= 2
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    if name == "joint_vs_sca.ipynb":
        assert "2 draws solved now" in text and "sca-paper" in text
    elif name == "full_vs_half_duplex.ipynb":
        assert "full duplex pays" in text and "half duplex success" in text
    elif name == "flying_without_future_csi.ipynb":
        assert "paper: 12 flights flown now" in text and "hedged-hd" in text
        assert "strong-los: 4 flights flown now" in text
    else:
        assert "complete outer loops" in text and "cross" in text
