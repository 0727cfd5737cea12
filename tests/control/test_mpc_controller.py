"""The MPC controller on single ticks: torques, schedule, graceful degradation, bad input."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from legnav_jax import robot_model
from legnav_jax.control import mpc, raibert, registry, srb
from legnav_jax.control import qp as qp_lib

ROBOT = "a1"


@pytest.fixture(scope="module")
def setup():
    controller = mpc.make(ROBOT)
    params = controller.default_params()
    mj_model = robot_model.load_sensed_model(ROBOT)
    pose = robot_model.standing_pose(ROBOT)
    # The standing state from C MuJoCo's forward pass (as mjx.Data: what the controller
    # reads), which needs no XLA compilation of mjx.forward; the trunk 2 mm under the
    # standing height (which leaves the feet 1.4 mm above the floor), so that the feet
    # touch it and their contact sensors read the touch.
    c_data = mujoco.MjData(mj_model)
    c_data.qpos[robot_model.ROOT_POS] = (0.0, 0.0, pose.height - 2e-3)
    c_data.qpos[robot_model.ROOT_QUAT] = (1.0, 0.0, 0.0, 0.0)
    c_data.qpos[robot_model.JOINT_QPOS] = pose.joint_vector()
    mujoco.mj_forward(mj_model, c_data)
    data = mjx.put_data(mj_model, c_data)
    act = jax.jit(controller.act)
    return controller, params, data, act


def test_registry_makes_mpc():
    assert isinstance(registry.make("mpc", ROBOT), mpc.Mpc)


def test_composite_body_matches_model_mass(setup):
    controller, params, _, _ = setup
    mj_model = robot_model.load_mj_model(ROBOT)
    np.testing.assert_allclose(float(params.body.mass), mj_model.body_mass.sum(), rtol=1e-6)
    inertia = np.asarray(params.body.inertia)
    # Symmetric positive definite, and at least the trunk's own inertia on the diagonal.
    np.testing.assert_allclose(inertia, inertia.T, atol=1e-7)
    assert np.all(np.linalg.eigvalsh(inertia) > 0)
    trunk = mj_model.body_inertia[controller.trunk_id]
    assert np.all(np.diag(inertia) > trunk)


def test_standing_tick_pushes_down_with_stance_legs(setup):
    controller, params, data, act = setup
    state, command = act(params, controller.init(params), data, jnp.zeros(3))
    assert bool(state.converged) and bool(state.solver_ok) and bool(state.torque_ok)
    forces = np.asarray(state.forces)
    mg = float(params.body.mass) * raibert.GRAVITY
    # A zero command stands on all four feet; they carry about the weight, pushing up.
    assert np.all(forces[:, 2] > 0.1 * mg)
    assert 0.7 * mg < forces[:, 2].sum() < 1.5 * mg
    assert np.all(np.abs(forces[:, :2]) <= controller.problem.mu * forces[:, 2:] + 1e-3)
    # Stance legs are torque-controlled: no stiffness, feed-forward from -J^T f.
    np.testing.assert_array_equal(command.kp, 0.0)
    # Carrying the weight loads every knee.
    tau = np.asarray(command.tau_ff).reshape(4, 3)
    assert np.all(np.abs(tau[:, 2]) > 1.0)
    # Mirror legs get mirrored abduction torques and equal hip and knee torques.
    np.testing.assert_allclose(tau[0, 1:], tau[1, 1:], rtol=0.05, atol=0.05)


def test_schedule_matches_raibert_swing_legs(setup):
    controller, params, data, act = setup
    v_cmd = jnp.array([0.2, 0.0, 0.0])
    state = controller.init(params)
    for _ in range(12):
        contacts = mpc.contact_schedule(
            params.swing, state.swing.time, v_cmd, controller.problem.dt, controller.problem.horizon
        )
        state, command = act(params, state, data, v_cmd)
        # The swing legs (Raibert) and the MPC agree on who is on the ground.
        np.testing.assert_array_equal(np.asarray(state.swing.in_stance), np.asarray(contacts[0]))
        stance = np.repeat(np.asarray(contacts[0]), 3)
        kp = np.asarray(command.kp)
        assert np.all(kp[stance] == 0.0) and np.all(kp[~stance] > 0.0)
        np.testing.assert_array_equal(np.asarray(command.tau_ff)[~stance], 0.0)
        # Swing feet get no force.
        np.testing.assert_array_equal(np.asarray(state.forces)[~np.asarray(contacts[0])], 0.0)


def test_a_stance_leg_waits_for_its_foot_to_touch_down(setup):
    """A leg whose stance phase has begun is a stance leg only once its foot has touched
    the floor in that phase: before, it keeps the Raibert joint PD and gets no force; a
    foot that bounces after touchdown stays in stance; a new stance phase waits for a new
    touchdown."""
    controller, params, data, act = setup
    feet = np.asarray(controller.foot_sensors)
    assert np.all(np.asarray(data.sensordata)[feet] > 0)  # standing: every foot down
    airborne = data.replace(sensordata=data.sensordata.at[feet[0]].set(0.0))  # FR up
    state, command = act(params, controller.init(params), airborne, jnp.zeros(3))
    np.testing.assert_array_equal(np.asarray(state.touched), [False, True, True, True])
    np.testing.assert_array_equal(np.asarray(state.forces)[0], 0.0)
    kp, tau = np.asarray(command.kp).reshape(4, 3), np.asarray(command.tau_ff).reshape(4, 3)
    assert np.all(kp[0] > 0.0) and np.all(kp[1:] == 0.0)
    np.testing.assert_array_equal(tau[0], 0.0)
    # The three feet down carry the weight alone.
    mg = float(params.body.mass) * raibert.GRAVITY
    assert 0.7 * mg < float(state.forces[1:, 2].sum()) < 1.5 * mg

    state, command = act(params, state, data, jnp.zeros(3))  # FR touches down
    assert bool(jnp.all(state.touched)) and np.all(np.asarray(command.kp) == 0.0)
    state, _ = act(params, state, airborne, jnp.zeros(3))  # and bounces
    assert bool(jnp.all(state.touched))

    # Swing ends the phase; the next stance of FR waits for its own touchdown.
    swing = jnp.array([False, True, True, True])
    state = state.replace(touched=controller.stance_legs(state, airborne, swing))
    again = controller.stance_legs(state, airborne, jnp.ones(4, bool))
    np.testing.assert_array_equal(np.asarray(again), [False, True, True, True])
    # Without foot sensors the schedule alone decides.
    blind = dataclasses.replace(controller, foot_sensors=None)
    np.testing.assert_array_equal(np.asarray(blind.stance_legs(state, airborne, swing)), swing)


def test_trot_schedule_alternates_pairs():
    params = mpc.make(ROBOT).default_params().swing
    sched = np.asarray(
        mpc.contact_schedule(params, jnp.float32(0.0), jnp.array([0.2, 0, 0]), 0.025, 40)
    )
    period = float(params.stance_duration / params.duty_factor)
    # FR with RL, FL with RR; each leg in stance for duty_factor of the time.
    np.testing.assert_array_equal(sched[:, 0], sched[:, 3])
    np.testing.assert_array_equal(sched[:, 1], sched[:, 2])
    assert abs(sched[: round(period / 0.025), 0].mean() - float(params.duty_factor)) < 0.06
    standing = mpc.contact_schedule(params, jnp.float32(0.3), jnp.zeros(3), 0.025, 10)
    assert bool(jnp.all(standing))


def test_nan_state_gives_finite_torques_and_flags(setup):
    controller, params, data, act = setup
    bad = data.replace(qpos=data.qpos.at[robot_model.JOINT_QPOS.start].set(jnp.nan))
    state, command = act(params, controller.init(params), bad, jnp.array([0.2, 0.0, 0.0]))
    for field in dataclasses.fields(command):
        if field.name in ("q_des", "qd_des"):
            continue
        assert bool(jnp.all(jnp.isfinite(getattr(command, field.name)))), field.name
    assert bool(jnp.all(jnp.isfinite(command.tau_ff)))
    assert not bool(state.torque_ok) or not bool(state.solver_ok)
    assert bool(jnp.all(jnp.isfinite(state.forces)))


def test_unconverged_solve_still_gives_bounded_forces(setup):
    controller, params, data, _ = setup
    # Two ADMM iterations from a poor warm start cannot converge; the applied forces must
    # still respect the pyramid and the normal-force bounds.
    rushed = dataclasses.replace(controller, solver=qp_lib.ADMMConfig(iterations=2, rho_updates=1))
    cstate = rushed.init(params)
    cstate = cstate.replace(warm=cstate.warm.replace(x=cstate.warm.x + 50.0))
    state, command = jax.jit(rushed.act)(params, cstate, data, jnp.array([0.2, 0.0, 0.1]))
    assert not bool(state.converged)
    forces = np.asarray(state.forces)
    mg = float(params.body.mass) * raibert.GRAVITY
    cfg = controller.problem
    stance = forces[:, 2] > 0
    assert np.all(forces[stance, 2] <= cfg.fz_max * mg + 1e-3)
    assert np.all(forces[stance, 2] >= cfg.fz_min * mg - 1e-3)
    assert np.all(np.abs(forces[:, :2]) <= cfg.mu * forces[:, 2:] + 1e-3)
    assert bool(jnp.all(jnp.isfinite(command.tau_ff)))


def test_clip_forces_projects_into_the_bounds():
    cfg = srb.SrbConfig(mu=0.5, fz_min=0.1, fz_max=2.0)
    mg = jnp.float32(100.0)
    forces = jnp.array(
        [[30.0, -40.0, 50.0], [1.0, 1.0, 500.0], [5.0, 0.0, -10.0], [3.0, 3.0, 30.0]]
    )
    stance = jnp.array([1.0, 1.0, 1.0, 0.0])
    clipped = np.asarray(mpc.clip_forces(cfg, forces, stance, mg))
    np.testing.assert_allclose(clipped[0], [25.0, -25.0, 50.0])  # pyramid: |f_t| <= 25
    np.testing.assert_allclose(clipped[1], [1.0, 1.0, 200.0])  # f_z <= 2 m g
    np.testing.assert_allclose(clipped[2], [5.0, 0.0, 10.0])  # f_z >= 0.1 m g
    np.testing.assert_allclose(clipped[3], 0.0)  # swing foot


def test_act_vmaps_and_leaves_inputs_unchanged(setup):
    controller, params, data, _ = setup
    cstate = controller.init(params)
    before = jax.tree_util.tree_map(np.asarray, cstate)
    batch = 2
    stack = lambda t: jax.tree_util.tree_map(lambda x: jnp.stack([x] * batch), t)  # noqa: E731
    v = jnp.array([[0.2, 0.0, 0.0], [0.0, 0.1, 0.1]])
    states, commands = jax.jit(jax.vmap(lambda s, d, c: controller.act(params, s, d, c)))(
        stack(cstate), stack(data), v
    )
    assert commands.tau_ff.shape == (batch, 12)
    assert states.forces.shape == (batch, 4, 3)
    jax.tree_util.tree_map(
        np.testing.assert_array_equal, before, jax.tree_util.tree_map(np.asarray, cstate)
    )


def test_bad_mpc_table_raises(monkeypatch):
    table = {
        "horizon": 10,
        "dt": 0.025,
        "weights": [1.0] * 12,
        "force_weight": 1e-5,
        "mu": 0.5,
        "fz_min": 0.1,
        "fz_max": 10.0,
    }
    monkeypatch.setattr(mpc.robots, "load_section", lambda name, section: dict(table))
    with pytest.raises(ValueError, match="weights"):
        mpc.srb_config(ROBOT)
    del table["mu"]
    with pytest.raises(ValueError, match="missing mu"):
        mpc.srb_config(ROBOT)


def test_advance_reference_moves_the_held_pose_by_the_body_command():
    # Facing +y (yaw pi/2): 0.2 m/s forward and 0.1 m/s left for 0.5 s, turning 0.4 rad/s.
    pose = jnp.array([1.0, 2.0, np.pi / 2])
    moved = mpc.advance_reference(pose, jnp.array([0.2, 0.1, 0.4]), 0.5)
    np.testing.assert_allclose(moved, [1.0 - 0.05, 2.0 + 0.1, np.pi / 2 + 0.2], atol=1e-6)


def test_the_leash_pulls_a_held_reference_within_its_length(setup):
    """A held reference farther than the leash (m, rad) from the measured pose is pulled
    back along the same direction to exactly the leash; a closer one is kept."""
    controller, params, data, _ = setup
    x0, _, _ = controller.srb_state(data)
    measured = np.array(
        [float(x0[srb.POS.start]), float(x0[srb.POS.start + 1]), float(x0[srb.YAW])]
    )
    leash_m, leash_rad = (float(v) for v in params.leash)
    state = controller.init(params).replace(anchored=jnp.ones((), bool))
    far = measured + np.array([3 * leash_m, 4 * leash_m, 2.5 * leash_rad])
    start = np.asarray(controller.leashed_reference(params, state.replace(reference=far), x0))
    np.testing.assert_allclose(start[:2] - measured[:2], [0.6 * leash_m, 0.8 * leash_m], atol=1e-6)
    np.testing.assert_allclose(start[2] - measured[2], leash_rad, atol=1e-6)
    near = measured + np.array([0.3 * leash_m, 0.0, -0.5 * leash_rad])
    kept = np.asarray(controller.leashed_reference(params, state.replace(reference=near), x0))
    np.testing.assert_allclose(kept, near, atol=1e-6)
    # Before the first tick nothing is held: the reference is the measured pose.
    fresh = controller.leashed_reference(params, controller.init(params), x0)
    np.testing.assert_allclose(np.asarray(fresh), measured, atol=1e-6)
