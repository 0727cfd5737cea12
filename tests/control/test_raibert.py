"""The Raibert controller makes every robot stand, track its Table 1 limits and not fall."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from controller_bars import check_never_falls, check_stands_still, check_tracks

from legnav_jax.control import raibert, registry
from legnav_jax.control.base import JointCommand

ROBOTS = ("a1", "aliengo", "spot")


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_stands_still_for_5_s(walks, robot):
    check_stands_still(robot, walks(robot)[1])


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_tracks_random_commands_within_limits(walks, robot):
    commands, run = walks(robot)
    check_tracks(robot, commands, run, slice(1, None))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
def test_never_falls_on_flat_ground_in_20_s(walks, robot):
    check_never_falls(robot, walks(robot)[1])


def test_registry_makes_raibert_and_rejects_unknown():
    controller = registry.make("raibert", "a1")
    assert isinstance(controller, raibert.Raibert)
    assert "raibert" in registry.names()
    with pytest.raises(ValueError, match="unknown controller 'nope'.*raibert"):
        registry.make("nope", "a1")


def test_act_is_jittable_vmappable_and_pure():
    from mujoco import mjx

    from legnav_jax import robot_model

    controller = registry.make("raibert", "a1")
    params = controller.default_params()
    mj_model = robot_model.load_mj_model("a1")
    data = mjx.make_data(mjx.put_model(mj_model))
    qpos = data.qpos.at[robot_model.ROOT_QUAT].set(jnp.array([1.0, 0, 0, 0]))
    qpos = qpos.at[robot_model.JOINT_QPOS].set(robot_model.standing_pose("a1").joint_vector())
    data = data.replace(qpos=qpos)
    cstate = controller.init(params)
    before = jax.tree_util.tree_map(np.array, cstate)
    batch = jax.tree_util.tree_map(lambda x: jnp.stack([x, x]), (cstate, data))
    v = jnp.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.1]])
    out_state, command = jax.jit(jax.vmap(controller.act, (None, 0, 0, 0)))(
        params, batch[0], batch[1], v
    )
    assert isinstance(command, JointCommand)
    assert command.q_des.shape == (2, 12) and command.tau_ff.shape == (2, 12)
    assert np.all(np.isfinite(np.asarray(command.q_des)))
    np.testing.assert_allclose(np.asarray(out_state.time), controller.control_dt)
    # Standing at the standing pose under a zero command: targets are the standing pose.
    np.testing.assert_allclose(
        np.asarray(command.q_des[0]), robot_model.standing_pose("a1").joint_vector(), atol=2e-3
    )
    jax.tree_util.tree_map(np.testing.assert_array_equal, before, cstate)


def test_bad_gains_raise():
    with pytest.raises(ValueError, match="kp needs 3"):
        raibert._leg_gains([1.0, 2.0], "a1", "kp")


def test_walking_restarts_cleanly_after_standing():
    """After seconds of standing, the first walking tick keeps every foot where it is.

    Two bugs this guards against, both of which tipped the robots over when a command
    followed a stand: stance feet anchored when standing began swept back by v_des times
    the whole standing time at once, and a free-running gait clock restarted a leg at
    mid-swing. Held at lift-off after a standing period, the gait starts from stance.
    """
    from mujoco import mjx

    from legnav_jax import robot_model

    controller = registry.make("raibert", "a1")
    params = controller.default_params()
    data = mjx.make_data(mjx.put_model(robot_model.load_mj_model("a1")))
    qpos = data.qpos.at[robot_model.ROOT_QUAT].set(jnp.array([1.0, 0, 0, 0]))
    standing = robot_model.standing_pose("a1").joint_vector()
    data = data.replace(qpos=qpos.at[robot_model.JOINT_QPOS].set(standing))
    act = jax.jit(controller.act)

    cstate = controller.init(params)
    stand_ticks = round(3.0 / controller.control_dt)
    for _ in range(stand_ticks):
        cstate, _ = act(params, cstate, data, jnp.zeros(3))
    period = float(params.stance_duration / params.duty_factor)
    assert float(cstate.time) == pytest.approx(float(params.duty_factor) * period, rel=1e-5)

    cstate, command = act(params, cstate, data, jnp.array([0.1, 0.05, 0.05]))
    # Stance feet move by v_des * dt (a few mm) and the lifting pair starts at zero
    # height: every joint target stays within 0.05 rad of the standing pose.
    np.testing.assert_allclose(np.asarray(command.q_des), standing, atol=0.05)
    assert float(cstate.stand_time) == 0.0
    # A single zero tick while walking (a command crossing zero) keeps the clock running.
    t = float(cstate.time)
    cstate, _ = act(params, cstate, data, jnp.zeros(3))
    assert float(cstate.time) == pytest.approx(t + controller.control_dt, rel=1e-5)


def _foot_targets(controller, params, time, v_cmd, vx=0.0):
    """Trunk-frame foot targets [4, 3] (FK of the commanded joint angles) of the tick at
    gait time ``time``, the trunk standing with forward velocity ``vx``, every leg's phase
    begun at time 0 from the nominal foot position."""
    from mujoco import mjx

    from legnav_jax import robot_model
    from legnav_jax.control import kinematics

    mj_model = robot_model.load_mj_model(controller.robot)
    data = mjx.make_data(mjx.put_model(mj_model))
    qpos = data.qpos.at[robot_model.ROOT_QUAT].set(jnp.array([1.0, 0, 0, 0]))
    qpos = qpos.at[robot_model.JOINT_QPOS].set(
        robot_model.standing_pose(controller.robot).joint_vector()
    )
    data = data.replace(qpos=qpos, qvel=data.qvel.at[robot_model.ROOT_LINVEL].set([vx, 0, 0]))
    period = float(params.stance_duration / params.duty_factor)
    phase = np.mod(time / period + np.asarray(raibert.TROT_OFFSETS), 1.0)
    cstate = raibert.RaibertState(
        time=jnp.float32(time),
        anchor=controller.nominal_feet()[:, :2],
        anchor_time=jnp.zeros(4, jnp.float32),
        in_stance=jnp.asarray(phase < float(params.duty_factor)),  # no phase change now
        stand_time=jnp.float32(0.0),
    )
    _, command = jax.jit(controller.act)(params, cstate, data, jnp.asarray(v_cmd, jnp.float32))
    q = command.q_des.reshape(4, 3)
    sides = jnp.asarray(robot_model.LEG_SIDE)
    hips = jnp.asarray(controller.leg.hip_positions())
    return np.asarray(kinematics.legs_fk(q, sides, controller.leg) + hips), phase


def test_swing_feet_land_at_the_raibert_point_with_velocity_feedback():
    """p = p_hip + v T_stance / 2 + k (v - v_des): a trunk faster than commanded lands its
    swing foot further ahead, by k (v - v_des)."""
    controller = registry.make("raibert", "a1")
    params = controller.default_params()
    duty, stance_s = float(params.duty_factor), float(params.stance_duration)
    period = stance_s / duty
    time = 0.999 * period  # FR (and RL) at the very end of their swing
    k = float(params.placement_gain)
    vx = 0.3
    slow, phase = _foot_targets(controller, params, time, [0.1, 0.0, 0.0], vx=vx)
    matched, _ = _foot_targets(controller, params, time, [vx, 0.0, 0.0], vx=vx)
    swing_s = (phase[0] - duty) / (1.0 - duty)
    blend = 0.5 * (1.0 - np.cos(np.pi * swing_s))
    nominal = np.asarray(controller.nominal_feet())
    # Commanded what it does: the landing point is p_hip + v T / 2 (x; y unchanged).
    np.testing.assert_allclose(
        matched[0, :2], nominal[0, :2] + blend * np.array([vx * 0.5 * stance_s, 0.0]), atol=2e-4
    )
    # Commanded slower than it goes: further ahead by k (v - v_des).
    np.testing.assert_allclose(slow[0, 0] - matched[0, 0], blend * k * (vx - 0.1), atol=2e-4)
    assert slow[0, 0] - matched[0, 0] > 0.5 * k * (vx - 0.1)
    np.testing.assert_allclose(slow[0, 1], matched[0, 1], atol=2e-4)


def test_swing_apex_is_the_swing_height_over_the_stance_feet():
    controller = registry.make("raibert", "a1")
    params = controller.default_params()
    duty, period = float(params.duty_factor), float(params.stance_duration / params.duty_factor)
    time = period * (duty + 0.5 * (1.0 - duty))  # FR and RL mid-swing, FL and RR in stance
    targets, phase = _foot_targets(controller, params, time, [0.2, 0.0, 0.0])
    assert phase[0] > duty and phase[1] < duty
    np.testing.assert_allclose(targets[0, 2] - targets[1, 2], float(params.swing_height), atol=2e-4)


def test_stance_feet_sweep_back_at_the_hip_velocity_of_a_turn():
    """A stance foot moves at minus the commanded hip velocity, turning included: v +
    wz x p_hip, so under a pure turn the feet circle the trunk."""
    controller = registry.make("raibert", "a1")
    params = controller.default_params()
    duty, period = float(params.duty_factor), float(params.stance_duration / params.duty_factor)
    time = 0.25 * duty * period  # FR and RL a quarter into their stance
    wz = 0.4
    targets, phase = _foot_targets(controller, params, time, [0.0, 0.0, wz])
    nominal = np.asarray(controller.nominal_feet())
    for leg in (0, 3):
        assert phase[leg] < duty
        hip_velocity = wz * np.array([-nominal[leg, 1], nominal[leg, 0]])
        np.testing.assert_allclose(
            targets[leg, :2], nominal[leg, :2] - hip_velocity * time, atol=2e-4
        )
