"""The MJX wheeled backend (PyRobot's LoCoBot): the model's numbers, the drive's rates,
walls, no sideways motion, NaN recovery and the registry's checks."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs import registry, wheeled
from legnav_jax.robot_model import PARK_DISTANCE
from legnav_jax.scenes.types import as_rows, cylinder
from legnav_jax.tasks.pointnav import PointNavConfig

NAV_DT = 0.5
PARKED = [PARK_DISTANCE, PARK_DISTANCE, PARK_DISTANCE + 0.1, PARK_DISTANCE + 0.1]
WALL_X = 2.0
BOXES = jnp.asarray([[WALL_X, -2.0, WALL_X + 0.5, 2.0]] + [PARKED] * 5, jnp.float32)
"""[6, 4] axis-aligned boxes: a wall across the way at x = 2 m, the rest parked."""
ROWS = as_rows(BOXES)
"""[6, 6] the same as obstacle rows, the shape ``init`` is compiled for."""


@pytest.fixture(scope="module")
def drive():
    """The backend, and its jitted init (of a pose and [6, 6] rows) and move.

    The rows are an argument of init, never a default: a default would be a constant of
    its own compiled program, a second compilation of the MJX forward pass."""
    backend = wheeled.make("locobot", wheeled.WheeledConfig(nav_dt=NAV_DT))
    params = backend.default_params()

    @jax.jit
    def init(pose, rows):
        return backend.init(params, jax.random.key(0), rows, pose)

    move = jax.jit(lambda s, v: backend.move(params, s, v, jax.random.key(1)))
    return backend, init, move


def _run(init, move, pose, commands, rows=ROWS):
    state = init(jnp.asarray(pose, jnp.float32), rows)
    motions = []
    for v in commands:
        state, motion = move(state, jnp.asarray(v, jnp.float32))
        motions.append(motion)
    return state, motions


def test_model_has_pyrobots_masses_and_wheels_on_the_floor():
    backend = wheeled.make("locobot")
    model = backend.mj_model
    # Kobuki 2.4, plates 1.28, arm 1.235, mast 0.508, head 0.111, wheels and casters 0.04.
    np.testing.assert_allclose(model.body_subtreemass[backend.robot.trunk_id], 5.574, atol=1e-6)
    wheels = backend.robot.wheels
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for name in wheeled.WHEEL_JOINTS:
        geom = model.geom(name)
        assert geom.size[0] == pytest.approx(wheels.wheel_radius)
        assert data.geom_xpos[geom.id][2] == pytest.approx(wheels.wheel_radius, abs=1e-6)
    left, right = (data.geom_xpos[model.geom(n).id][1] for n in wheeled.WHEEL_JOINTS)
    assert left - right == pytest.approx(wheels.wheel_separation)


def test_wheel_speeds_are_the_differential_drive_kinematics():
    wheels = wheeled.wheel_params("locobot")
    left, right = np.asarray(wheels.wheel_speeds(jnp.array([0.4, 0.3, 1.0])))
    r, half = wheels.wheel_radius, 0.5 * wheels.wheel_separation
    assert r * (left + right) / 2 == pytest.approx(0.4, rel=1e-6)  # vy is not used
    assert r * (right - left) / (2 * half) == pytest.approx(1.0, rel=1e-6)


def test_drives_straight_and_turns_at_the_commanded_rates(drive):
    backend, init, move = drive
    # Straight: after the 1 m/s^2 ramp (0.5 s), 0.5 m/s.
    state, motions = _run(init, move, [0.0, 0.0, 0.0], [[0.5, 0.0, 0.0]] * 3)
    speed = float(state.data.qvel[0])
    assert speed == pytest.approx(0.5, rel=0.02)
    pose = np.asarray(motions[-1].pose)
    assert abs(pose[1]) < 1e-3 and abs(pose[2]) < 1e-3
    # Turning in place at 1 rad/s, ramped at 2 rad/s^2.
    state, motions = _run(init, move, [0.0, 0.0, 0.3], [[0.0, 0.0, 1.0]] * 3)
    yaw = np.asarray([m.pose[2] for m in motions])
    assert (yaw[2] - yaw[1]) / NAV_DT == pytest.approx(1.0, rel=0.02)
    assert np.linalg.norm(np.asarray(motions[-1].pose[:2])) < 0.01
    assert not any(bool(m.collided | m.fell | m.invalid) for m in motions)


def test_a_sideways_command_does_not_move_it_sideways(drive):
    _, init, move = drive
    _, motions = _run(init, move, [0.0, 0.0, 0.0], [[0.0, 0.5, 0.0]] * 2)
    np.testing.assert_allclose(np.asarray(motions[-1].pose), [0.0, 0.0, 0.0], atol=2e-3)


def test_a_wall_stops_it_and_is_reported(drive):
    _, init, move = drive
    # 0.6 m/s for 4.5 s would reach x = 2.5; the wall's face is at x = 2.
    _, motions = _run(init, move, [0.5, 0.0, 0.0], [[0.6, 0.0, 0.0]] * 9)
    collided = [bool(m.collided) for m in motions]
    assert collided[-1] and not collided[0]
    radius = 0.5 * robots.load("locobot").footprint.width
    assert float(motions[-1].pose[0]) == pytest.approx(WALL_X - radius, abs=0.02)
    assert not any(bool(m.fell | m.invalid) for m in motions)


def test_a_cylinder_stops_it_and_is_reported(drive):
    backend, init, move = drive
    # A pillar of radius 0.15 m ahead: the base's 12-sided prism (a mesh; radius 0.178 m)
    # meets it as a capsule, which MJX collides with meshes.
    # 3 s at 0.6 m/s would reach x = 2.2; the pillar's face is at x = 1.85. (Pushed on,
    # the base slides off the frictionless pillar, turning.)
    rows = ROWS.at[0].set(cylinder(WALL_X, 0.0, 0.15))
    _, motions = _run(init, move, [0.5, 0.0, 0.0], [[0.6, 0.0, 0.0]] * 6, rows)
    collided = [bool(m.collided) for m in motions]
    assert collided[-1] and not collided[0]
    radius = 0.5 * robots.load("locobot").footprint.width
    gap = min(float(np.linalg.norm(np.asarray(m.pose[:2]) - [WALL_X, 0.0])) for m in motions)
    assert gap > 0.15 + radius - 0.02, "drove into the pillar"
    assert not any(bool(m.fell | m.invalid) for m in motions)
    # Within 1.5 m (the window) of the robot, the pillar slot carries the cylinder.
    params, nominal = backend.default_params(), factors_lib.nominal_factors()
    model = backend._model(params, nominal, rows, jnp.array([1.0, 0.0]))
    pillar = backend.robot.pillar_ids[0]
    np.testing.assert_allclose(model.geom_pos[pillar], [WALL_X, 0.0, 1.25], atol=1e-6)
    np.testing.assert_allclose(model.geom_size[pillar], [0.15, 1.25, 0.0], atol=1e-6)


def test_a_diverged_state_is_flagged_and_restarts_at_its_last_pose(drive):
    _, init, move = drive
    state = init(jnp.asarray([1.0, 0.5, 0.2], jnp.float32), ROWS)
    state = state.replace(data=state.data.replace(qvel=state.data.qvel.at[0].set(jnp.nan)))
    state, motion = move(state, jnp.asarray([0.5, 0.0, 0.0]))
    assert bool(motion.invalid) and not bool(motion.collided)
    np.testing.assert_allclose(np.asarray(motion.pose), [1.0, 0.5, 0.2], atol=1e-6)
    leaves = jax.tree_util.tree_leaves(state)
    assert all(
        np.isfinite(np.asarray(x)).all() for x in leaves if jnp.issubdtype(x.dtype, jnp.floating)
    )


def test_registry_builds_it_and_names_what_it_cannot_simulate():
    options = dataclasses.replace(PointNavConfig(robot="locobot"), control_dt=NAV_DT)
    backend, params = registry.make_backend("wheeled", robots.load("locobot"), options)
    assert backend.ticks * backend.substeps * backend.physics_dt == pytest.approx(NAV_DT)
    with pytest.raises(ValueError, match=r"no \[wheeled\] table"):
        registry.make_backend("wheeled", robots.load("a1"), options)
    measured = dataclasses.replace(options, measured_model="lab_robot.xml")
    with pytest.raises(ValueError, match="legged MJCF"):
        registry.make_backend("wheeled", robots.load("locobot"), measured)
    with pytest.raises(ValueError, match="whole number of control ticks"):
        wheeled.make("locobot", wheeled.WheeledConfig(nav_dt=0.015))
