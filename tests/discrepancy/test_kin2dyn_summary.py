"""experiments/kin2dyn_summary.py pools the eval reports of a kin2dyn study correctly."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "kin2dyn_summary.py"


def _report(success: float, n: int, fell: float | None) -> dict:
    metrics = {"success": {"mean": success, "n": n}, "spl": {"mean": success / 2, "n": n},
               "collisions": {"mean": 3.0, "n": n}}
    if fell is not None:
        metrics["fell"] = {"mean": fell, "n": n}
    return {"metrics": metrics}


def test_summary_pools_training_seeds_with_wilson_intervals(tmp_path):
    rates = {("base", 0): 0.5, ("base", 1): 0.7, ("extended", 0): 0.9, ("extended", 1): 0.8}
    for (name, seed), rate in rates.items():
        run = tmp_path / f"{name}_s{seed}"
        run.mkdir()
        (run / "eval_kinematic.json").write_text(json.dumps(_report(rate, 20, 0.0)))
        (run / "eval_dynamic.json").write_text(json.dumps(_report(rate - 0.1, 20, 0.25)))
    out = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path), "2"],
                         capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    base = summary["base/dynamic"]["success"]
    assert base["n"] == 40 and base["mean"] == pytest.approx(0.5)
    assert base["per_training_seed"] == pytest.approx([0.4, 0.6])
    assert base["seed_std"] == pytest.approx(0.1414, abs=1e-3)
    low, high = base["ci95"]
    assert 0.34 < low < 0.5 < high < 0.66
    assert summary["extended/kinematic"]["success"]["mean"] == pytest.approx(0.85)
    assert summary["extended/dynamic"]["fell"]["mean"] == pytest.approx(0.25)
    assert "base/dynamic" in out.stdout


def test_summary_names_missing_reports(tmp_path):
    out = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path), "1"],
                         capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode != 0 and "missing eval reports" in out.stderr
