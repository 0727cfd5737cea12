"""experiments/sweep.ipynb runs end to end at a tiny scale."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "experiments" / "sweep.ipynb"


@pytest.mark.slow
def test_sweep_notebook_trains_and_plots(tmp_path, monkeypatch):
    monkeypatch.setenv("LEGNAV_SWEEP_SCALE", "tiny")
    monkeypatch.setenv("LEGNAV_SWEEP_DIR", str(tmp_path))
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOK.parents[1])}},
    ).execute()
    assert (tmp_path / "sweep_curves.png").stat().st_size > 0
    for lr in ("0.0003", "0.001"):
        lines = (tmp_path / f"lr_{lr}" / "metrics.jsonl").read_text().splitlines()
        assert len(lines) == 3
    outputs = "".join(
        o.get("text", "")
        for c in notebook.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
    )
    assert "final success" in outputs
