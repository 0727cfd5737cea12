"""``collect``: the command schedule, the fall mask and a tiny MJX log that ``analyze`` reads."""

import jax
import numpy as np
import pytest

from legnav_jax.discrepancy import collect
from legnav_jax.velocity_log import read_log

LIMITS = (0.5, 0.4, 0.3)


def test_piecewise_commands_hold_and_stay_within_limits():
    cmd = np.asarray(collect.piecewise_commands(jax.random.key(1), LIMITS, 64, 10, 3, 0.25))
    assert cmd.shape == (64, 10, 3)
    assert np.all(np.abs(cmd) <= np.asarray(LIMITS) + 1e-6)
    # Held for 3 steps: steps 0-2, 3-5, 6-8 equal; the last segment is cut to one step.
    for a, b in ((0, 3), (3, 6), (6, 9)):
        assert np.all(cmd[:, a:b] == cmd[:, a : a + 1])
    assert np.any(cmd[:, 2] != cmd[:, 3])
    zero = (cmd[:, ::3] == 0.0).mean()
    assert 0.15 < zero < 0.35, f"zero-axis share {zero:.2f}, expected about 0.25"


def test_piecewise_commands_all_zero_when_p_zero_is_one():
    cmd = collect.piecewise_commands(jax.random.key(2), LIMITS, 4, 6, 2, 1.0)
    assert not np.any(np.asarray(cmd))


def test_valid_mask_ends_each_episode_before_its_first_fall_or_nan():
    fell = np.array([[0, 0, 1, 0], [0, 0, 0, 0], [1, 0, 0, 0]], bool)
    invalid = np.array([[0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0]], bool)
    mask = collect.valid_mask(fell, invalid)
    np.testing.assert_array_equal(mask, [[1, 1, 0, 0], [1, 1, 1, 0], [0, 0, 0, 0]])


@pytest.mark.parametrize("kwargs", [dict(steps=1), dict(p_zero=1.5), dict(hold=0)])
def test_bad_config_is_refused(kwargs):
    with pytest.raises(ValueError):
        collect.CollectConfig(**kwargs)


@pytest.mark.slow
def test_collect_writes_a_log_that_analyze_reads(tmp_path):
    # A batch of 4 x 20 steps: the shape of tests/control's A1 Raibert walk, whose compiled
    # rollout the persistent compilation cache then hands over (or takes from this one).
    cfg = collect.CollectConfig(robot="a1", episodes=4, steps=20, hold=2, batch=4, seed=3)
    path, summary = collect.collect_to_csv(cfg, tmp_path / "a1.csv")
    log = read_log(path)
    assert summary["episodes"] == len(log.episodes) == 4
    assert log.dt == pytest.approx(1.0)
    assert log.cmd.shape[1] == 20
    # The robot walks: achieved velocity follows the command's sign on forward steps.
    moving = np.abs(log.cmd[..., 0]) > 0.1
    assert moving.any()
    agree = np.sign(log.vel[..., 0][moving]) == np.sign(log.cmd[..., 0][moving])
    assert agree.mean() > 0.7
