"""Per-environment randomisation end to end: factors drawn at every reset, applied by the
simulator and reported as the privileged observation."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robots, train
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs import kinematic
from legnav_jax.tasks.pointnav import PointNavConfig, make_env

RANGES = factors_lib.Randomization(
    friction=(0.2, 2.0), payload=(0.5, 5.0), payload_x=(-0.1, 0.1), motor_strength=(0.9, 1.1)
)


def _one_step_episodes(corridor_env):
    """The corridor (of the ``corridor_env`` fixture), with one episode that starts 0.2 m
    from the goal: standing still succeeds at the first step, so every step starts a new
    episode."""
    _, params = corridor_env
    bank, episodes = params.scenes, params.episodes
    goal = np.asarray(episodes.goal[0])
    start = np.array([[goal[0] - 0.2, goal[1], 0.0]], np.float32)
    episodes = episodes.replace(
        scene=episodes.scene[:1],
        field=episodes.field[:1],
        start=jnp.asarray(start),
        goal=episodes.goal[:1],
        start_geodesic=jnp.asarray([0.2], jnp.float32),
    )
    assert float(bank.extent[0, 0]) > start[0, 0] + 1.0
    return bank, episodes


@pytest.mark.slow
def test_every_reset_draws_new_factors_that_the_simulator_applies_and_reports(corridor_env):
    """Four resets with four keys (``AutoReset`` resets with a fresh key of the stepped
    state, tested in ``test_pointnav``): each draws its own factors within the ranges, the
    privileged observation reports them and the simulator's model applies them. Reset
    alone compiles: the step's program would add half a minute on a CPU and nothing here."""
    bank, episodes = _one_step_episodes(corridor_env)
    env, params = make_env(PointNavConfig(robot="spot", sim="dynamic"), bank, episodes)
    physics = params.backend.physics.replace(randomization=RANGES)
    params = params.replace(backend=params.backend.replace(physics=physics))
    state = jax.jit(jax.vmap(env.reset, (None, 0)))(params, jax.random.split(jax.random.key(0), 4))
    seen = np.asarray(state.obs.privileged.factors)  # [4 episodes, 17]
    for a in range(4):
        for b in range(a):
            assert abs(seen[a, 15] - seen[b, 15]) > 1e-4  # friction
            assert abs(seen[a, 0] - seen[b, 0]) > 1e-4  # payload
            assert np.all(np.abs(seen[a, 3:15] - seen[b, 3:15]) > 0)  # every motor
    for name, column in (("friction", 15), ("payload", 0), ("payload_x", 1)):
        low, high = getattr(RANGES, name)
        assert seen[:, column].min() >= low and seen[:, column].max() <= high
    low, high = RANGES.motor_strength
    assert seen[:, 3:15].min() >= low and seen[:, 3:15].max() <= high
    np.testing.assert_array_equal(seen[:, 2], 0.0)  # payload_y fixed at 0
    np.testing.assert_array_equal(seen[:, 16], 0.0)  # flat floor
    # The observation is what the simulator of that episode applies.
    backend = env.backend
    model_of = jax.jit(backend._model)
    base = params.backend.physics.model
    trunk, feet = backend.robot.trunk_id, backend.robot.friction_ids
    for i in (0, 3):
        factors = jax.tree_util.tree_map(lambda x, i=i: x[i], state.sim.backend.factors)
        model = model_of(params.backend, factors, bank.boxes[0], jnp.zeros(2))
        e = seen[i]
        np.testing.assert_allclose(model.body_mass[trunk] - base.body_mass[trunk], e[0], rtol=1e-5)
        np.testing.assert_allclose(
            model.geom_friction[feet, 0] / base.geom_friction[feet, 0], e[15], rtol=1e-5
        )
        np.testing.assert_array_equal(np.asarray(factors.motor_strength), e[3:15])


def test_the_kinematic_backend_reports_nominal_factors_and_refuses_randomization(corridor_env):
    robot = robots.load("spot")
    bank, episodes = _one_step_episodes(corridor_env)
    env, params = make_env(PointNavConfig(robot="spot"), bank, episodes)
    state = jax.jit(env.reset)(params, jax.random.key(0))
    np.testing.assert_array_equal(state.obs.privileged.factors, factors_lib.NOMINAL_PRIVILEGED)
    np.testing.assert_allclose(state.obs.privileged.pose, episodes.start[0])
    assert int(state.obs.privileged.episode) == 0
    options = dataclasses.replace(PointNavConfig(), randomization="seed")
    with pytest.raises(ValueError, match="randomization 'seed' varies physical factors"):
        kinematic.make_backend(robot, options)
    with pytest.raises(ValueError, match="unknown randomization 'ice'"):
        train.make_env(train.TrainConfig(sim="dynamic", randomization="ice"), num_scenes=1)


def test_the_train_command_line_passes_randomization_to_the_environment():
    args = train._parser().parse_args(["--sim", "dynamic", "--randomize", "seed"])
    assert train.config_from_args(args).randomization == "seed"
    with pytest.raises(SystemExit):
        train._parser().parse_args(["--randomize", "ice"])


def test_the_hard_conditions_fix_one_factor_each_in_the_dynamic_backend():
    """rough, slippery and payload: the comparisons' conditions, by name, as the dynamic
    backend draws them at a reset (the reset's use of the draw is tested above)."""
    from legnav_jax.envs import dynamic, mjx_robot

    nominal = factors_lib.nominal_factors()
    expected = {
        "rough": {"terrain_scale": 0.15},
        "slippery": {"friction": 0.2},
        "payload": {"payload": 6.0},
    }
    assert set(expected) | {"none"} == set(factors_lib.HARD_CONDITIONS)
    for name, fixed in expected.items():
        options = PointNavConfig(robot="a1", sim="dynamic", randomization=name)
        backend, params = dynamic.make_backend(robots.load("a1"), options)
        factors = mjx_robot.randomize(params.physics, jax.random.key(1))
        for field in ("friction", "payload", "terrain_scale", "motor_strength", "payload_pos"):
            want = fixed.get(field, getattr(nominal, field))
            np.testing.assert_allclose(getattr(factors, field), want, rtol=1e-6, err_msg=name)
        # Rough ground needs a height-field floor, as high as the condition's scale.
        assert (backend.config.terrain_cells > 0) == (name == "rough")
        if name == "rough":
            assert backend.config.terrain_max_height == pytest.approx(0.15)
