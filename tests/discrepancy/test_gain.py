"""Held-out scores: SE(2) integration, its inverse, pose error, NLL of a known model."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.discrepancy import (
    AxisParams,
    ExtendedModel,
    integrate,
    log_from_arrays,
    pose_error,
    scores,
    twist_from_poses,
)
from legnav_jax.envs.kinematic import integrate_twist


def test_integrate_matches_the_kinematic_backend_and_inverts():
    rng = np.random.default_rng(0)
    twist = rng.uniform(-0.5, 0.5, (4, 6, 3))
    poses = integrate(twist, 0.7)
    for i in range(6):
        expected = np.stack(
            [
                np.asarray(
                    integrate_twist(
                        jnp.asarray(poses[n, i]), jnp.asarray(twist[n, i]), jnp.asarray(0.7)
                    )
                )
                for n in range(4)
            ]
        )
        d = poses[:, i + 1] - expected
        d[:, 2] = np.angle(np.exp(1j * d[:, 2]))
        np.testing.assert_allclose(d, 0.0, atol=1e-5)
    np.testing.assert_allclose(twist_from_poses(poses, 0.7), twist, atol=1e-9)


def test_quarter_turn_by_hand():
    # vx = 1 m/s, wz = pi/2 rad/s for 1 s: a quarter circle of radius 2/pi, ending at
    # (2/pi, 2/pi) facing +y.
    pose = integrate(np.array([[[1.0, 0.0, math.pi / 2]]]), 1.0)[0, -1]
    np.testing.assert_allclose(pose, [2 / math.pi, 2 / math.pi, math.pi / 2], atol=1e-12)


def test_pose_error_of_a_perfect_model_is_zero_and_a_biased_one_is_not():
    rng = np.random.default_rng(1)
    cmd = rng.uniform(-0.5, 0.5, (3, 25, 3))
    log = log_from_arrays(cmd, cmd, 1.0)
    exact = pose_error(ExtendedModel(), log)
    assert exact["windows"] == 6 and exact["position_m"] == pytest.approx(0.0, abs=1e-12)
    # A 0.1 m/s forward bias with no turning drifts 1 m in 10 s.
    straight = cmd.copy()
    straight[..., 2] = 0.0
    log = log_from_arrays(straight, straight, 1.0)
    biased = pose_error(ExtendedModel(vx=AxisParams(bias=0.1)), log)
    assert biased["position_m"] == pytest.approx(1.0, rel=1e-9)


def test_nll_per_step_of_a_gaussian_by_hand():
    """Residuals all 0 under std (0.1, 0.2, 0.4): NLL = sum of log(sqrt(2 pi) std)."""
    cmd = np.full((2, 5, 3), 0.3)
    model = ExtendedModel(vx=AxisParams(std0=0.1), vy=AxisParams(std0=0.2), wz=AxisParams(std0=0.4))
    s = scores(model, log_from_arrays(cmd, cmd, 1.0))
    expected = sum(math.log(math.sqrt(2 * math.pi) * sd) for sd in (0.1, 0.2, 0.4))
    assert s["nll"] == pytest.approx(expected) and s["rmse"] == 0.0
