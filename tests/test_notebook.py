"""experiments/sweep.ipynb runs end to end at a tiny scale."""

from __future__ import annotations

import json
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "experiments" / "sweep.ipynb"


def _run(path: Path, timeout: int) -> str:
    """Executes the notebook at ``path`` from the repository root; returns the text its
    code cells printed."""
    notebook = nbformat.read(path, as_version=4)
    NotebookClient(
        notebook,
        timeout=timeout,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK.parents[1])}},
    ).execute()
    return "".join(
        o.get("text", "")
        for c in notebook.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
    )


@pytest.mark.slow
def test_sweep_notebook_trains_and_plots(tmp_path, monkeypatch):
    monkeypatch.setenv("LEGNAV_SWEEP_SCALE", "tiny")
    monkeypatch.setenv("LEGNAV_SWEEP_DIR", str(tmp_path))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    outputs = _run(NOTEBOOK, timeout=600)
    assert (tmp_path / "sweep_curves.png").stat().st_size > 0
    for lr in ("0.0003", "0.001"):
        lines = (tmp_path / f"lr_{lr}" / "metrics.jsonl").read_text().splitlines()
        assert len(lines) == 3
    assert "final success" in outputs


TRANSFER = NOTEBOOK.parent / "transfer_study.ipynb"
H100_CELLS = NOTEBOOK.parent / "results" / "transfer_spot_h100"


def test_transfer_notebook_regenerates_the_studys_figures_and_tables(tmp_path, monkeypatch):
    """From the committed H100 cells, into a folder of its own."""
    monkeypatch.setenv("LEGNAV_TRANSFER_DIR", str(H100_CELLS))
    monkeypatch.setenv("LEGNAV_TRANSFER_FIGURES", str(tmp_path))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    outputs = _run(TRANSFER, timeout=300)
    for name in ("heatmap_30M_none.png", "heatmap_30M_slippery.png", "training_curves.png"):
        assert (tmp_path / name).stat().st_size > 0
    # The table's numbers are the cells': Spot's kinematic policy in MJX with Raibert, the
    # mean over the training seeds whose cell is in the folder.
    cells = sorted(H100_CELLS.glob("eval__kinematic__s*__30M__dynamic_raibert__none.json"))
    assert cells
    success = np.mean([json.loads(c.read_text())["metrics"]["success"]["mean"] for c in cells])
    row = next(
        line
        for line in outputs.splitlines()
        if line.split()[:4] == ["30M", "none", "kinematic", "dynamic_raibert"]
    )
    assert "robot spot" in outputs and f"{100 * success:.1f}" in row
    assert "device time of the cells" in outputs
