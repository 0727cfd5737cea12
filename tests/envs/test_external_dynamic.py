"""The MJX backend on a user's MJCF (MuJoCo Menagerie's A1): our Raibert trot, tuned on
the project's A1, stands and walks the lab's A1; the flags that ask for it reach it."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from legnav_jax import robot_model, robots, train
from legnav_jax.discrepancy import __main__ as discrepancy_cli
from legnav_jax.envs import command_rollout, dynamic, kinematic
from legnav_jax.robot_model import external
from legnav_jax.tasks.pointnav import PointNavConfig

EXTERNAL = Path(
    os.environ.get(
        "LEGNAV_EXTERNAL_ROBOTS", Path(__file__).resolve().parents[3] / "shared" / "external_robots"
    )
)
A1 = EXTERNAL / "unitree_a1" / "scene.xml"
MODELS = {"a1": A1, "spot": EXTERNAL / "boston_dynamics_spot" / "scene.xml"}
pytestmark = pytest.mark.skipif(
    not A1.exists(), reason=f"{EXTERNAL} is absent (set LEGNAV_EXTERNAL_ROBOTS)"
)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["a1", "spot"])
def test_raibert_stands_and_walks_the_external_robots(robot):
    # Without the parts' self-collisions (half the CPU time; none happen in a trot).
    config = dynamic.DynamicConfig(
        walls=False, model_file=str(MODELS[robot]), self_collisions=False
    )
    backend = dynamic.make(robot, "raibert", config)
    parts = backend.robot.robot_ids
    assert not backend.robot.mj_model.geom_conaffinity[parts].any()
    assert backend.physics_dt == pytest.approx(0.002)  # the file's step, not the project's
    assert backend.robot.mj_model.opt.iterations == 100  # and its solver (Menagerie's default)
    steps = 3
    commands = jnp.zeros((2, steps, 3)).at[1, :, 0].set(0.2)
    _, run = command_rollout.rollout_in_chunks(backend, lambda key: commands, 2, 2, 0)
    assert not run.fell.any() and not run.invalid.any()
    vel = command_rollout.body_velocity(run.poses, backend.config.nav_dt)
    standing, walking = vel[0, 1:], vel[1, 1:]
    assert np.abs(standing[:, :2]).max() < 0.05 and np.abs(standing[:, 2]).max() < 0.05
    # The lab's robots (A1: joint damping 1-2, friction loss; Spot: 50.3 kg where the
    # project's model, which the trot was tuned on, has 32.5) walk slower than the
    # command and than the project's models (0.19-0.2 m/s), but they walk.
    assert 0.1 < walking[:, 0].mean() < 0.2
    assert np.abs(walking[:, 1]).max() < 0.05


@pytest.mark.parametrize("robot", ["a1", "spot"])
@pytest.mark.parametrize("terrain_cells", [0, 8])
def test_mjx_takes_the_external_models_among_walls_and_on_rough_ground(robot, terrain_cells):
    """Every robot-wall and robot-floor pair has an MJX collision function and every
    contact a supported cone (Menagerie's A1 has hip cylinders and elliptic cones)."""
    config = dynamic.DynamicConfig(
        walls=True, model_file=str(MODELS[robot]), terrain_cells=terrain_cells
    )
    backend = dynamic.make(robot, "raibert", config)
    params = backend.default_params()
    data = mjx.make_data(params.physics.model)  # raises on an unsupported pair or cone
    assert data.qpos.shape == (19,)


def test_wall_slots_collide_with_the_external_robots_body():
    spec = external.load(A1, "a1").spec
    spec.geom("wall0").pos = [0.2, 0.0, 0.8]  # through the trunk's front (placed before
    model = spec.compile()  # compiling: C MuJoCo's broadphase keeps static geoms' boxes)
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    data.qpos[2] = 0.8
    wall = robot_model.wall_geom_ids(model)[0]
    mujoco.mj_forward(model, data)
    touching = {
        int(g)
        for c in data.contact[: data.ncon]
        for g in (c.geom1, c.geom2)
        if wall in (c.geom1, c.geom2)
    }
    assert touching - {int(wall)}, "the wall slot touched none of the robot's geoms"


def test_measured_model_flags_reach_the_configs(tmp_path):
    args = discrepancy_cli.parser().parse_args(
        ["collect", "--robot", "a1", "--out", "x.csv", "--measured-model", str(A1)]
    )
    assert args.measured_model == str(A1) and args.model_mapping is None
    train_args = train._parser().parse_args(
        ["--robot", "a1", "--sim", "dynamic", "--measured-model", str(A1), "--preset", "none"]
    )
    config = train.config_from_args(train_args)
    assert config.measured_model == str(A1) and config.self_collisions
    quick = train._parser().parse_args(
        [
            "--sim",
            "dynamic",
            "--measured-model",
            str(A1),
            "--no-self-collisions",
            "--preset",
            "none",
        ]
    )
    assert train.config_from_args(quick).self_collisions is False
    assert train.config_from_dict(config.to_dict()) == config


def test_the_kinematic_backend_refuses_a_measured_model():
    options = dataclasses.replace(PointNavConfig(), measured_model=str(A1))
    with pytest.raises(ValueError, match="use --sim dynamic"):
        kinematic.make_backend(robots.load("a1"), options)


def test_mpc_plans_with_the_measured_robots_own_mass_properties():
    """MPC's single rigid body is the simulated robot's: Menagerie's Spot weighs 50.3 kg
    where the project's model (the controller's own robot) weighs 32.5; Raibert, which
    has no model, keeps its numbers."""
    config = dynamic.DynamicConfig(
        walls=False, model_file=str(MODELS["spot"]), self_collisions=False
    )
    measured = dynamic.make("spot", "mpc", config).default_params().controller
    ours = dynamic.make("spot", "mpc").default_params().controller
    lab = mujoco.MjModel.from_xml_path(str(MODELS["spot"]))
    assert float(measured.body.mass) == pytest.approx(float(lab.body_mass.sum()), rel=1e-5)
    assert float(ours.body.mass) == pytest.approx(32.5, rel=1e-4)
    assert float(measured.body_height) > float(ours.body_height)
    np.testing.assert_array_equal(measured.stance_kd, ours.stance_kd)  # the [mpc] gains
    raibert = dynamic.make("spot", "raibert", config)
    for got, want in zip(
        jax.tree_util.tree_leaves(raibert.default_params().controller),
        jax.tree_util.tree_leaves(raibert.controller.default_params()),
        strict=True,
    ):
        np.testing.assert_array_equal(got, want)
