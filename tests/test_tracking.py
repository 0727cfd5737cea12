"""The tracking run's outputs: the measured-data CSV and the binned summary (no simulation)."""

import numpy as np
import pytest

from legnav_jax import tracking
from legnav_jax.velocity_log import read_log


def _commands_and_velocities(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    cmd = np.repeat(rng.uniform(-0.5, 0.5, (4, 1, 3)), 5, axis=1)
    return cmd, cmd + rng.normal(0.0, 0.01, cmd.shape)


def test_log_round_trips_through_the_measured_data_reader(tmp_path):
    cmd, vel = _commands_and_velocities()
    path = tracking.write_tracking_log(tmp_path / "t.csv", cmd, vel, 1.0)
    log = read_log(path)
    assert log.episodes == ("0", "1", "2", "3")
    np.testing.assert_allclose(log.cmd, cmd, atol=1e-5)
    np.testing.assert_allclose(log.vel, vel, atol=1e-5)
    assert log.dt == 1.0


def test_log_ends_an_episode_at_its_first_nan_and_drops_too_short_ones(tmp_path):
    cmd, vel = _commands_and_velocities()
    vel[1, 3:] = np.nan  # NaN state from step 3 on: 3 rows kept
    vel[2, 1:] = np.nan  # 1 finite step: fewer than MIN_STEPS, left out
    vel[3, 2, 0] = np.nan  # a NaN in one axis ends the episode too
    log = read_log(tracking.write_tracking_log(tmp_path / "t.csv", cmd, vel, 1.0))
    assert log.episodes == ("0", "1", "3")
    np.testing.assert_array_equal(log.mask.sum(1), [5, 3, 2])
    np.testing.assert_allclose(log.vel[1, :3], vel[1, :3], atol=1e-5)


def test_log_of_only_nan_rollouts_is_refused_without_writing(tmp_path):
    cmd, vel = _commands_and_velocities()
    with pytest.raises(ValueError, match="invalid_episodes"):
        tracking.write_tracking_log(tmp_path / "t.csv", cmd, np.full_like(vel, np.nan), 1.0)
    assert not (tmp_path / "t.csv").exists()


def test_summary_bins_errors_by_commanded_speed():
    cmd = np.zeros((2, 4, 3))
    cmd[0, :, 0] = 0.1  # slow episode, exact tracking
    cmd[1, :, 0] = 0.9  # fast episode, lags by 0.2 m/s
    vel = cmd.copy()
    vel[1, :, 0] -= 0.2
    summary = tracking.summarise(cmd, vel, warmup=2, num_bins=2, max_speed=1.0)
    slow, fast = summary["by_commanded_speed"]
    assert (slow["count"], fast["count"]) == (2, 2)
    assert slow["vx_mean"] == pytest.approx(0.0)
    assert fast["vx_mean"] == pytest.approx(-0.2)
    assert summary["overall"]["vx_mean_abs"] == pytest.approx(0.1)
