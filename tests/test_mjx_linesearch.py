"""The early-exit line search computes MJX's states bit for bit, in a program that differs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.extend import core as jax_core
from mujoco import mjx
from mujoco.mjx._src import solver as mjx_solver

from legnav_jax import robot_model
from legnav_jax.bench import dynamic as bench_dynamic
from legnav_jax.envs import mjx_linesearch, mjx_robot

STEPS = 12
BATCH = 3


@pytest.fixture(scope="module")
def robot():
    """The project's A1 on open ground with MuJoCo's default line-search budget (50)."""
    return mjx_robot.make_robot(
        "a1", mjx_robot.PhysicsConfig(walls=False, solver_iterations=20, ls_iterations=50)
    )


def rollout(robot, linesearch: str):
    """[BATCH] robots dropped from 2 cm above standing, joints pushed by random torques."""
    params = robot.default_params()
    model = params.model
    rng = np.random.default_rng(0)
    torques = jnp.asarray(rng.uniform(-3.0, 3.0, (BATCH, STEPS, robot_model.NUM_JOINTS)))
    qpos = jnp.asarray(robot.standing_qpos).at[2].add(0.02)

    def one(tau):
        data = mjx.forward(model, mjx.make_data(model).replace(qpos=qpos))

        def physics_step(data, ctrl):
            data = mjx_linesearch.step(model, data.replace(ctrl=ctrl), linesearch)
            return data, data.qpos

        return jax.lax.scan(physics_step, data, tau)[1]

    return jax.vmap(one), torques


def count_whiles(jaxpr) -> int:
    count = 0
    for eqn in jaxpr.eqns:
        count += eqn.primitive.name == "while"
        for sub in jax_core.jaxprs_in_params(eqn.params):
            count += count_whiles(sub)
    return count


def test_the_pinned_mjx_has_the_loop_it_replaces():
    assert mjx_linesearch.supported()


def test_auto_exits_early_only_for_large_budgets():
    assert mjx_linesearch.resolve("auto", 6) == "scan"
    assert mjx_linesearch.resolve("auto", mjx_linesearch.EARLY_EXIT_ABOVE) == "scan"
    assert mjx_linesearch.resolve("auto", 50) == "early_exit"
    assert mjx_linesearch.resolve("scan", 50) == "scan"
    assert mjx_linesearch.resolve("early_exit", 6) == "early_exit"
    with pytest.raises(ValueError, match="one of .*'fast'"):
        mjx_linesearch.resolve("fast", 6)
    with pytest.raises(ValueError, match="linesearch must be one of"):
        mjx_robot.make_robot("a1", mjx_robot.PhysicsConfig(walls=False, linesearch="fast"))


def test_early_exit_gives_the_scans_states_bit_for_bit(robot):
    states = {}
    for linesearch in ("scan", "early_exit"):
        run, torques = rollout(robot, linesearch)
        jaxpr = jax.make_jaxpr(run)(torques).jaxpr
        states[linesearch] = (np.asarray(jax.jit(run)(torques)), count_whiles(jaxpr))
    (scan, scan_whiles), (early, early_whiles) = states["scan"], states["early_exit"]
    assert early_whiles > scan_whiles  # the line search became a while loop
    assert np.all(np.isfinite(scan)) and np.abs(scan[:, -1] - scan[:, 0]).max() > 1e-3
    np.testing.assert_array_equal(early, scan)


def test_the_library_loop_is_restored_after_tracing(robot):
    library = mjx_solver._while_loop_scan
    run, torques = rollout(robot, "early_exit")
    jax.make_jaxpr(run)(torques)
    assert mjx_solver._while_loop_scan is library
    with pytest.raises(RuntimeError), mjx_linesearch._early_exit():
        assert mjx_solver._while_loop_scan is not library
        raise RuntimeError
    assert mjx_solver._while_loop_scan is library


def test_bench_dynamic_refuses_an_unknown_linesearch_before_building_anything():
    with pytest.raises(SystemExit, match="--linesearch 'scan,fast': each must be one of auto"):
        bench_dynamic.main(["--robots", "a1", "--linesearch", "scan,fast"])
