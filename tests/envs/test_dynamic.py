"""The MJX backend: MotionBackend shapes under jit + vmap, walls, NaN handling, hooks."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from legnav_jax import robot_model
from legnav_jax.envs import dynamic
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs.types import Motion
from legnav_jax.scenes.types import PAD_BOX, WALL_HEIGHT

ROBOT = "spot"
NUM_BOXES = 48
WALL_X = 1.2  # m, near face of the wall in front of env 0


def _boxes(*real):
    boxes = np.tile(PAD_BOX, (NUM_BOXES, 1))
    for i, b in enumerate(real):
        boxes[i] = b
    return jnp.asarray(boxes)


@pytest.fixture(scope="module")
def spot():
    """Backend, params and the jitted, vmapped init and move (batch of two)."""
    backend = dynamic.make(ROBOT, "raibert")
    params = backend.default_params()
    init = jax.jit(jax.vmap(backend.init, (None, 0, 0, 0)))
    move = jax.jit(jax.vmap(backend.move, (None, 0, 0, 0)))
    boxes = jnp.stack([_boxes((WALL_X, -2.0, WALL_X + 0.2, 2.0)), _boxes()])
    keys = jax.random.split(jax.random.key(0), 2)
    state = init(params, keys, boxes, jnp.zeros((2, 3)))
    return backend, params, move, state, keys


def test_ramp_command_limits_the_change_per_axis():
    v = dynamic.ramp_command(
        jnp.array([0.5, 0.0, 0.1]), jnp.array([-0.5, 0.02, 0.1]), jnp.array([0.04, 0.04, 0.06])
    )
    np.testing.assert_allclose(v, [0.46, 0.02, 0.1], atol=1e-7)
    # Ticks of 0.02 s at 1 m/s^2: a full reversal of Spot's 0.5 m/s takes 50 ticks (1 s).
    step = jax.jit(
        lambda v, _: (dynamic.ramp_command(v, -0.5 * jnp.ones(3), 0.02 * jnp.ones(3)), v)
    )
    _, path = jax.lax.scan(step, 0.5 * jnp.ones(3), None, length=51)
    assert np.all(np.diff(np.asarray(path[:, 0])) <= 0.0)
    assert float(path[49, 0]) > -0.5 + 1e-3 and float(path[50, 0]) == pytest.approx(-0.5)


def test_nearest_walls_clips_sorts_and_parks():
    boxes = _boxes((3.0, -1.0, 3.2, 1.0), (0.5, -10.0, 0.7, 10.0), (20.0, 0.0, 21.0, 1.0))
    pos, size = dynamic.nearest_walls(boxes, jnp.zeros(2), window=1.5, num_slots=4)
    # Only the long wall at x in [0.5, 0.7] reaches into the +-1.5 m window: clipped to y
    # in [-1.5, 1.5], it is a 0.2 x 3 m box centred at (0.6, 0).
    np.testing.assert_allclose(pos[0], [0.6, 0.0, WALL_HEIGHT / 2], atol=1e-6)
    np.testing.assert_allclose(size[0], [0.1, 1.5, WALL_HEIGHT / 2], atol=1e-6)
    assert np.all(np.asarray(pos[1:, :2]) >= robot_model.PARK_DISTANCE)


@pytest.mark.slow
def test_motion_backend_shapes_under_jit_and_vmap(spot):
    backend, params, move, state, keys = spot
    before = jax.tree_util.tree_map(np.array, state)
    v = jnp.array([[0.3, 0.0, 0.0], [0.0, 0.0, 0.2]])
    new_state, motion = move(params, state, v, keys)
    assert isinstance(motion, Motion)
    assert motion.pose.shape == (2, 3) and motion.pose.dtype == jnp.float32
    for flag in (motion.collided, motion.fell, motion.invalid):
        assert flag.shape == (2,) and flag.dtype == jnp.bool_
    np.testing.assert_allclose(jax.vmap(backend.pose)(new_state), motion.pose, atol=1e-6)
    # 1 s at the default rate limit reaches these commands; the state carries them on.
    np.testing.assert_allclose(new_state.command, v, atol=1e-6)
    assert jax.tree_util.tree_structure(new_state) == jax.tree_util.tree_structure(state)
    # The input state is untouched (pure function).
    jax.tree_util.tree_map(np.testing.assert_array_equal, before, jax.device_get(state))
    assert backend.physics_steps_per_move == 250


@pytest.mark.slow
def test_wall_stops_the_robot_and_counts_a_collision(spot):
    _, params, move, state, keys = spot
    v = jnp.array([[0.5, 0.0, 0.0], [0.5, 0.0, 0.0]])
    collided, fell = np.zeros(2, bool), np.zeros(2, bool)
    for _ in range(4):
        state, motion = move(params, state, v, keys)
        collided |= np.asarray(motion.collided)
        fell |= np.asarray(motion.fell)
    x = np.asarray(motion.pose[:, 0])
    # Free robot walks about 2 m; the blocked one stops with its trunk (0.425 m ahead of
    # its centre) at the wall.
    assert x[1] > 1.5 and not collided[1]
    assert x[0] < WALL_X - 0.3, f"went through the wall: x = {x[0]:.2f}"
    assert collided[0]
    assert not fell.any(), "pushing into a wall at full speed must not tip the robot over"
    assert not np.asarray(motion.invalid).any()


@pytest.mark.slow
def test_nan_state_ends_invalid_with_finite_pose_and_state(spot):
    _, params, move, state, keys = spot
    v = jnp.array([[0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])
    data = state.data
    bad = state.replace(data=data.replace(qvel=data.qvel.at[0].set(jnp.nan)))
    clean_state, clean = move(params, state, v, keys)
    new_state, motion = move(params, bad, v, keys)
    assert bool(motion.invalid[0]) and not bool(motion.invalid[1])
    assert not bool(motion.fell[0]) and not bool(motion.collided[0])
    np.testing.assert_array_equal(np.asarray(motion.pose[0]), np.asarray(state.last_pose[0]))
    assert not np.asarray(new_state.command[0]).any(), "a restarted robot starts from rest"
    for leaf in jax.tree_util.tree_leaves(new_state):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            assert np.all(np.isfinite(np.asarray(leaf)))
    # The neighbour is unaffected.
    np.testing.assert_array_equal(np.asarray(motion.pose[1]), np.asarray(clean.pose[1]))
    # The restarted robot walks on from its last pose like a fresh one.
    _, after = move(params, new_state, v, keys)
    assert not bool(after.invalid[0]) and not bool(after.fell[0])
    np.testing.assert_allclose(np.asarray(after.pose[0]), np.asarray(clean.pose[0]), atol=0.05)


def _factors(**changes):
    return factors_lib.nominal_factors().replace(
        **{k: jnp.asarray(v, jnp.float32) for k, v in changes.items()}
    )


def test_friction_and_payload_factors_reach_the_model(spot):
    backend, params, _, _, _ = spot
    boxes, sim = _boxes(), backend.robot
    base = backend._model(params, _factors(), boxes, jnp.zeros(2))
    tuned = backend._model(params, _factors(friction=0.5, payload=3.0), boxes, jnp.zeros(2))
    ids = sim.friction_ids
    np.testing.assert_allclose(tuned.geom_friction[ids, 0], 0.5 * base.geom_friction[ids, 0])
    trunk = sim.trunk_id
    np.testing.assert_allclose(tuned.body_mass[trunk], base.body_mass[trunk] + 3.0, rtol=1e-6)
    # The params' model itself never changes.
    np.testing.assert_array_equal(
        params.physics.model.body_mass, backend.default_params().physics.model.body_mass
    )


def test_without_walls_the_factors_still_apply_and_wall_slots_stay_put():
    backend = dynamic.make("a1", "raibert", dynamic.DynamicConfig(walls=False))
    params = backend.default_params()
    factors = _factors(friction=0.5, payload=3.0)
    model = backend._model(params, factors, _boxes((0.2, -1.0, 0.4, 1.0)), jnp.zeros(2))
    m, sim = backend.mj_model, backend.robot
    ids, trunk, walls = sim.friction_ids, sim.trunk_id, sim.wall_ids
    np.testing.assert_allclose(
        model.geom_friction[ids, 0], 0.5 * m.geom_friction[ids, 0], rtol=1e-6
    )
    np.testing.assert_allclose(model.body_mass[trunk], m.body_mass[trunk] + 3.0, rtol=1e-6)
    # No slot is moved onto the box in reach: they collide with nothing anyway.
    np.testing.assert_allclose(model.geom_pos[walls], m.geom_pos[walls])
    np.testing.assert_allclose(model.geom_size[walls], m.geom_size[walls])


def test_bad_inputs_raise():
    backend = dynamic.make(ROBOT, "raibert")
    params = backend.default_params()
    with pytest.raises(ValueError, match=r"boxes must be \[N, 4\]"):
        backend.init(params, jax.random.key(0), jnp.zeros((48, 3)), jnp.zeros(3))
    with pytest.raises(ValueError, match="unknown robot"):
        dynamic.make("nope")
    with pytest.raises(ValueError, match="whole number of controller ticks"):
        dynamic.make(ROBOT, "raibert", dynamic.DynamicConfig(nav_dt=1.001))


@pytest.mark.slow
def test_oracle_reaches_an_easy_goal_in_the_dynamic_backend():
    from legnav_jax.planners.oracle import oracle_action
    from legnav_jax.tasks.pointnav import PointNavConfig, make_env

    config = PointNavConfig(robot=ROBOT, sim="dynamic", split="val", num_scenes=1)
    env, params = make_env(config)
    assert isinstance(env.backend, dynamic.DynamicBackend)
    # The easiest episode of the scene: shortest geodesic start distance.
    episode = int(np.argmin(np.asarray(params.episodes.start_geodesic)))
    start_distance = float(params.episodes.start_geodesic[episode])
    state = jax.jit(env.reset_to)(params, jax.random.key(0), jnp.int32(episode))

    @jax.jit
    def step(state):
        return env.step(params, state, oracle_action(env, params, state.obs))

    # Spot covers at most 0.5 m per 1 s step; allow detours and turning.
    for _ in range(int(3 * start_distance / 0.5) + 10):
        state = step(state)
        assert np.isfinite(float(state.reward))
        if bool(state.done):
            break
    metrics = state.metrics
    assert bool(state.done) and float(metrics.success) == 1.0, (
        f"oracle failed in MJX: distance left {float(metrics.distance_to_goal):.2f} m of "
        f"{start_distance:.2f} m, fell={float(metrics.fell)}"
    )


@pytest.mark.parametrize("walls", [True, False])
def test_walls_option_decides_whether_wall_slots_collide(walls):
    backend = dynamic.make("a1", "raibert", dynamic.DynamicConfig(walls=walls))
    m = backend.mj_model
    slot = int(backend.robot.wall_ids[0])
    # Wall slot 0 as a box right in front of the standing trunk, overlapping it.
    m.geom_pos[slot] = (0.3, 0.0, 0.3)
    m.geom_size[slot] = (0.1, 0.5, 0.3)
    m.geom_rbound[slot] = np.linalg.norm(m.geom_size[slot])
    m.geom_aabb[slot] = (0.0, 0.0, 0.0, *m.geom_size[slot])
    d = mujoco.MjData(m)
    d.qpos[:] = backend.robot.standing_qpos
    mujoco.mj_forward(m, d)
    touching = [c for c in d.contact[: d.ncon] if slot in c.geom]
    assert bool(touching) == walls
    assert backend.config.walls == walls and len(backend.robot.wall_ids) == len(
        dynamic.make("a1", "raibert").robot.wall_ids
    )


def test_terrain_factor_scales_the_height_field():
    config = dynamic.DynamicConfig(terrain_cells=8, terrain_size=4.0, terrain_max_height=0.05)
    backend = dynamic.make("a1", "raibert", config)
    assert backend.mj_model.nhfield == 1
    np.testing.assert_allclose(backend.mj_model.hfield_size[0][:3], [2.0, 2.0, 0.05])
    params = backend.default_params()
    pattern = np.asarray(params.physics.terrain)
    assert pattern.shape == (8, 8) and 0.0 <= pattern.min() < pattern.max() <= 1.0
    # A terrain scale of 0.02 m on a field whose unit is 0.05 m: data = pattern x 0.4.
    model = backend._model(params, _factors(terrain_scale=0.02), _boxes(), jnp.zeros(2))
    np.testing.assert_allclose(np.asarray(model.hfield_data), 0.4 * pattern.reshape(-1), rtol=1e-6)
    flat = backend._model(params, _factors(), _boxes(), jnp.zeros(2))
    assert not np.asarray(flat.hfield_data).any()
    with pytest.raises(ValueError, match="terrain_cells >= 2"):
        dynamic.make("a1", "raibert", dynamic.DynamicConfig(terrain_cells=1))
    with pytest.raises(ValueError, match="needs a height-field floor"):
        dynamic.make("a1", "raibert").default_params("seed")


def test_fine_physics_halves_the_step_and_triples_the_solver_at_the_controllers_rate():
    from legnav_jax import robots
    from legnav_jax.envs import physics
    from legnav_jax.tasks.pointnav import PointNavConfig

    spot = robots.load(ROBOT)
    base, _ = dynamic.make_backend(spot, PointNavConfig(sim="dynamic"))
    fine, params = dynamic.make_backend(spot, PointNavConfig(sim="dynamic", physics="mjx_fine"))
    assert fine.robot.physics_dt == pytest.approx(0.5 * base.robot.physics_dt)
    assert fine.substeps == 2 * base.substeps and fine.ticks == base.ticks
    assert fine.controller.control_dt == base.controller.control_dt
    opt = fine.robot.mj_model.opt
    assert (opt.iterations, opt.ls_iterations) == (12, 18)
    assert base.robot.mj_model.opt.iterations == 4
    assert float(params.physics.model.opt.timestep) == pytest.approx(fine.robot.physics_dt)
    with pytest.raises(ValueError, match="unknown physics 'bullet'.*mjx, mjx_fine"):
        dynamic.make_backend(spot, PointNavConfig(sim="dynamic", physics="bullet"))
    with pytest.raises(ValueError, match="timestep_scale must be > 0"):
        physics.PhysicsVariant(timestep_scale=0.0)
