"""The kin2dyn study scripts: the seed-pooled summary and the fall/contact attribution."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "kin2dyn_summary.py"


def _report(success: float, n: int, fell: float | None) -> dict:
    metrics = {
        "success": {"mean": success, "n": n},
        "spl": {"mean": success / 2, "n": n},
        "collisions": {"mean": 3.0, "n": n},
    }
    if fell is not None:
        metrics["fell"] = {"mean": fell, "n": n}
    return {"metrics": metrics}


def _summarize(*argv: str) -> subprocess.CompletedProcess:
    """``python experiments/kin2dyn_summary.py ARGV``, its output captured."""
    return subprocess.run(
        [sys.executable, str(SCRIPT), *argv],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def test_summary_pools_training_seeds_with_wilson_intervals(tmp_path):
    rates = {("base", 0): 0.5, ("base", 1): 0.7, ("extended", 0): 0.9, ("extended", 1): 0.8}
    for (name, seed), rate in rates.items():
        run = tmp_path / f"{name}_s{seed}"
        run.mkdir()
        (run / "eval_kinematic.json").write_text(json.dumps(_report(rate, 20, 0.0)))
        (run / "eval_dynamic.json").write_text(json.dumps(_report(rate - 0.1, 20, 0.25)))
    out = _summarize(str(tmp_path), "2")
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


def test_summary_takes_the_variants_named(tmp_path):
    for name, rate in (("base", 0.5), ("contact", 0.75)):
        run = tmp_path / f"{name}_s0"
        run.mkdir()
        for sim in ("kinematic", "dynamic"):
            (run / f"eval_{sim}.json").write_text(json.dumps(_report(rate, 20, 0.1)))
    out = _summarize(str(tmp_path), "1", "base", "contact")
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == {
        f"{m}/{s}" for m in ("base", "contact") for s in ("kinematic", "dynamic")
    }
    assert summary["contact/dynamic"]["success"]["mean"] == pytest.approx(0.75)
    assert (tmp_path / "summary.png").exists()


def test_summary_takes_the_sims_named_and_reports_the_share_of_the_gap_recovered(tmp_path):
    """The external-transfer layout: three evals per cell; base loses 0.4 to the lab's
    robot, fitted 0.1, so fitted recovers 0.75 of base's loss (and 0.5 of 0.2 to ours)."""
    success = {"base": (0.9, 0.7, 0.5), "fitted": (0.9, 0.8, 0.8)}
    sims = ("kinematic", "ours", "external")
    for name, rates in success.items():
        run = tmp_path / f"a1_{name}_s0"
        run.mkdir()
        for sim, rate in zip(sims, rates, strict=True):
            (run / f"eval_{sim}.json").write_text(json.dumps(_report(rate, 20, 0.0)))
    argv = [str(tmp_path), "1", "a1_base", "a1_fitted", "--sims", ",".join(sims)]
    out = _summarize(*argv)
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == {f"a1_{m}/{s}" for m in success for s in sims}
    assert "kinematic -> ours: a1_base +0.200, a1_fitted +0.100; a1_fitted recovers 0.50" in (
        out.stdout
    )
    assert "kinematic -> external: a1_base +0.400, a1_fitted +0.100; a1_fitted recovers 0.75" in (
        out.stdout
    )


def test_summary_names_missing_reports(tmp_path):
    out = _summarize(str(tmp_path), "1")
    assert out.returncode != 0 and "missing eval reports" in out.stderr


def test_fall_attribution_counts_falls_after_recent_collisions(experiment_script):
    # Two episodes, 6 steps: cumulative collision counts, fall flags, running masks.
    collisions = np.array([[0, 1], [1, 1], [1, 1], [1, 2], [1, 2], [1, 2]])
    fell = np.zeros((6, 2), int)
    fell[2, 0] = 1  # episode 0 falls one step after its collision at step 1
    fell[5, 1] = 1  # episode 1 falls two steps after its collision at step 3
    active = np.ones((6, 2), bool)
    active[3:, 0] = False  # episode 0 ended with its fall
    attribute = experiment_script("fall_contact.py").attribute
    now = attribute(collisions, fell, active, window=1)
    assert now["falls"] == 2 and now["falls_after_collision"] == 0
    assert now["steps_with_recent_collision"] == 3  # (0, ep1), (1, ep0), (3, ep1)
    two = attribute(collisions, fell, active, window=2)
    assert two["falls_after_collision"] == 1
    three = attribute(collisions, fell, active, window=3)
    assert three["falls_after_collision"] == 2 and three["ratio"] is None
    # Three collision steps, two of them followed by a fall within three steps.
    assert three["collision_steps"] == 3
    assert three["fall_per_collision"] == pytest.approx(2 / 3)
    low, high = three["fall_per_collision_ci95"]
    assert 0.2 < low < 2 / 3 < high < 0.95
    # Recent-collision steps: episode 0 steps 1-2, episode 1 all six.
    assert three["fall_rate_per_step_after_collision"] == pytest.approx(2 / 8)
