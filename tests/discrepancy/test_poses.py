"""Pose logs: velocities derived from noisy, irregular, gappy poses; measurement noise
told apart from actuation noise; the unit and format checks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from legnav_jax.discrepancy import __main__ as cli
from legnav_jax.discrepancy import poses
from legnav_jax.discrepancy.analyze import analyze, base_model
from legnav_jax.discrepancy.synth import EffectSpec, synth

SIGMA = (0.005, 0.005, 0.01)  # m, m, rad: motion capture's order of magnitude


@pytest.fixture(scope="module")
def truth():
    """Velocities of a hidden model (coupled base noise, vx gain 0.7), 24 x 30 steps."""
    base = base_model("coupled", 1.0)
    cmd, vel, _ = synth(base, [EffectSpec.parse("scale:vx:gain=0.7")], 24, 30, seed=3)
    return cmd, vel


def _derived_against_truth(derivation, vel):
    """[S, 3] derived - true velocity over the steps of unsplit episodes."""
    errors = []
    for i, episode in enumerate(derivation.log.episodes):
        if "#" not in episode:
            n = int(derivation.log.mask[i].sum())
            errors.append(derivation.log.vel[i, :n] - vel[int(episode), :n])
    return np.concatenate(errors)


def test_velocities_come_back_from_noisy_irregular_poses(truth):
    cmd, vel = truth
    rng = np.random.default_rng(0)
    tracks, commands = poses.synth_pose_log(cmd, vel, 1.0, 100.0, SIGMA, rng, dropout_s=2.0)
    d = poses.derive(tracks, commands, 1.0)
    # The pose noise is recovered from the raw samples...
    np.testing.assert_allclose(d.noise.sigma, SIGMA, rtol=0.05)
    # ... and the derived velocities scatter around the truth by what it predicts.
    error = _derived_against_truth(d, vel)
    np.testing.assert_allclose(np.abs(error.mean(0)), 0.0, atol=1e-3)
    np.testing.assert_allclose(error.std(0), d.noise.velocity_std, rtol=0.15)
    assert (d.noise.velocity_std < [0.005, 0.005, 0.01]).all()
    # Every dropout splits its episode; the steps it covers, and no others, are gone.
    split = {e.split("#")[0] for e in d.log.episodes if "#" in e}
    assert split == {str(e) for e in range(1, 24, 2)}
    assert 12 <= d.steps_dropped <= 12 * 4
    assert d.log.steps + d.steps_dropped == d.steps_commanded == 24 * 30


def test_measurement_noise_is_taken_out_of_the_fitted_actuation_noise(truth):
    """Coarse, noisy odometry (20 Hz, 3 cm, 0.03 rad): the noise fitted to the derived
    steps is inflated; with the measurement's share removed it is the hidden model's."""
    cmd, vel = truth
    rng = np.random.default_rng(1)
    tracks, commands = poses.synth_pose_log(cmd, vel, 1.0, 20.0, (0.03, 0.03, 0.03), rng)
    d = poses.derive(tracks, commands, 1.0)
    base = base_model("coupled", 1.0)
    fitted = analyze(d.log, base).diagnosis.model
    actuation = poses.actuation_only(fitted, d.noise.velocity_std)
    true_std = np.array([p.std0 for p in base.axes])
    as_measured = np.array([p.std0 for p in fitted.axes])
    corrected = np.array([p.std0 for p in actuation.axes])
    assert (as_measured > 1.05 * true_std).all()
    np.testing.assert_allclose(corrected, true_std, rtol=0.1)


def test_the_cli_analyzes_a_pose_log_into_an_actuation_only_model(truth, tmp_path):
    cmd, vel = truth
    rng = np.random.default_rng(2)
    tracks, commands = poses.synth_pose_log(cmd, vel, 1.0, 50.0, SIGMA, rng, dropout_s=1.5)
    pose_csv = poses.write_pose_log(tmp_path / "poses.csv", tracks)
    command_csv = poses.write_command_log(tmp_path / "commands.csv", commands)
    out = tmp_path / "report"
    argv = ["analyze", "--poses", str(pose_csv), "--commands", str(command_csv), "--out", str(out)]
    assert cli.main(argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert [e["name"] for e in report["effects"]] == ["scale"]
    model = json.loads((out / "model.json").read_text())
    measured = report["extended_model_as_measured"]
    vstd = report["measurement"]["velocity_std"]
    for axis in ("vx", "vy", "wz"):
        std0, fitted = model["axes"][axis]["std0"], measured["axes"][axis]["std0"]
        assert std0 == pytest.approx(np.sqrt(fitted**2 - vstd[axis] ** 2))
    assert (out / "derived_log.csv").exists()
    assert "Measurement noise" in (out / "report.md").read_text()
    assert cli.main(["analyze", "--poses", str(pose_csv), "--out", str(out)]) == 2


def _write(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def test_pose_logs_in_other_units_or_broken_get_named_errors(tmp_path):
    t = np.arange(0, 5, 0.01)
    x = 0.3 * t
    good = [("a", ti, xi, 0.0, 0.1 * ti) for ti, xi in zip(t, x, strict=True)]
    ok = _write(tmp_path / "ok.csv", "episode,t,x,y,yaw,quality", [(*r, 1) for r in good])
    assert poses.read_poses(ok)[0].pose.shape == (len(t), 3)
    mm = _write(
        tmp_path / "mm.csv",
        "episode,t,x,y,yaw",
        [(e, ti, 1000 * xi, y, w) for e, ti, xi, y, w in good],
    )
    with pytest.raises(ValueError, match="mm or cm"):
        poses.read_poses(mm)
    spin = 40 * t  # 0.7 rad/s in degrees, wrapped at 180
    deg = _write(
        tmp_path / "deg.csv",
        "episode,t,x,y,yaw",
        [("a", ti, xi, 0.0, (w + 180) % 360 - 180) for ti, xi, w in zip(t, x, spin, strict=True)],
    )
    with pytest.raises(ValueError, match="degrees"):
        poses.read_poses(deg)
    repeated = _write(tmp_path / "rep.csv", "episode,t,x,y,yaw", [*good[:10], good[5]])
    with pytest.raises(ValueError, match="repeats time"):
        poses.read_poses(repeated)
    missing = _write(tmp_path / "miss.csv", "episode,t,x,y", [r[:4] for r in good])
    with pytest.raises(ValueError, match="lacks columns"):
        poses.read_poses(missing)
    uneven = _write(
        tmp_path / "cmd.csv",
        "episode,t,cmd_vx,cmd_vy,cmd_wz",
        [("a", 0, 0.1, 0, 0), ("a", 1, 0.1, 0, 0), ("a", 2.5, 0, 0, 0)],
    )
    with pytest.raises(ValueError, match="uneven"):
        poses.read_commands(uneven)
    commands = {"b": (np.arange(3.0), np.zeros((3, 3)))}
    with pytest.raises(ValueError, match="no poses"):
        poses.derive(poses.read_poses(ok), commands, 1.0)
    late = {"a": (np.arange(3.0) + 100.0, np.zeros((3, 3)))}
    with pytest.raises(ValueError, match="one clock"):
        poses.derive(poses.read_poses(ok), late, 1.0)
