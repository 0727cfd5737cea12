"""``eval --advisor``: the safety advisor around a planner in the MJX backend, built by
eval's own setup. An advisor that always predicts falls stops the robot within a few
actions; one that never does leaves the planner's speed alone; the heads read the
proprioceptive history that the backend records."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import eval as eval_cli
from legnav_jax import robots
from legnav_jax.safety import heads, runtime

pytestmark = pytest.mark.slow

FLAGS = ["--planner", "visual", "--robot", "a1", "--sim", "dynamic", "--controller", "raibert"]
FLAGS += ["--num-scenes", "1", "--seeds", "1"]


def _constant_advisor(fall_bias: float, controller: str | None = None) -> runtime.Advisor:
    """Heads whose output ignores the history: collision never, fall sigmoid(bias)."""

    def constant(bias):
        params = heads.init(heads.FULL, jax.random.key(0))
        dense = params["params"]["Dense_1"]
        dense = {"kernel": jnp.zeros_like(dense["kernel"]), "bias": jnp.full((1,), bias)}
        return {"params": {**params["params"], "Dense_1": dense}}

    stats = heads.FeatureStats.identity()
    return runtime.Advisor(constant(-10.0), constant(fall_bias), stats, controller=controller)


@pytest.fixture(scope="module")
def advisor_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("advisors")
    return {
        name: runtime.save_advisor(folder / f"{name}.msgpack", _constant_advisor(bias), "a1")
        for name, bias in (("always", 10.0), ("never", -10.0))
    } | {
        "rma": runtime.save_advisor(
            folder / "rma.msgpack", _constant_advisor(-10.0, controller="rma"), "a1"
        )
    }


def _walker(setup):
    """``walk(agent_params, steps)``: the first val episode over ``steps`` actions (batch
    1), returning the last state, the distance walked, the speed limits and the forward
    actions. Every walk of one setup shares the jitted reset and step, so they compile
    once (agent params of the same structure: another advisor's heads, say)."""
    env, env_params, agent = setup.env, setup.env_params, setup.agent

    @jax.jit
    def one(state, carry, agent_params, key):
        act = agent.make_policy(env_params, agent_params)
        obs = jax.tree_util.tree_map(lambda x: x[None], state.obs)
        carry, step = act(obs, carry, key[None], True)
        return env.step(env_params, state, step.action[0]), carry, step.action[0, 0]

    reset = jax.jit(env.reset_to)

    def walk(agent_params, steps: int):
        state = reset(env_params, jax.random.key(0), jnp.int32(0))
        start = np.asarray(state.obs.nav.privileged.pose)
        # On the device, as the step's own carry is: an uncommitted first carry would make
        # the second call compile the step again.
        carry = jax.device_put(agent.initial_carry(1), jax.devices()[0])
        limits, forwards = [], []
        for i in range(steps):
            state, carry, forward = one(state, carry, agent_params, jax.random.key(i))
            limits.append(float(carry.core.speed_limit[0]))
            forwards.append(float(forward))
        moved = np.linalg.norm(np.asarray(state.obs.nav.privileged.pose)[:2] - start[:2])
        return state, moved, np.array(limits), np.array(forwards)

    return walk


def test_the_advisor_flag_slows_the_planner_only_when_it_predicts_falls(advisor_files, capsys):
    args = eval_cli._parser().parse_args([*FLAGS, "--advisor", str(advisor_files["always"])])
    setup = eval_cli.setup(args)
    assert "warning" not in capsys.readouterr().err  # the file names no controller
    vmax = float(robots.load("a1").velocity_limits[0])

    walk = _walker(setup)
    state, stopped, limits, forwards = walk(setup.agent.params, 8)
    # The heads run every other 0.1 s action (5 Hz); each predicted fall takes 0.2 m/s off.
    np.testing.assert_allclose(limits, np.maximum(0.0, vmax - 0.2 * (np.arange(8) // 2 + 1)))
    assert np.all(forwards <= limits / vmax + 1e-6)
    # What the heads read: the last 50 proprioceptive pairs, recorded as the robot walks.
    history = np.asarray(state.obs.history)
    assert history.shape == (50, heads.PAIR_SIZE) and np.abs(history).sum() > 0

    never = runtime.load_advisor(advisor_files["never"], robot="a1")
    _, walked, limits, forwards = walk((setup.agent.params[0], never), 8)
    np.testing.assert_allclose(limits, vmax)
    assert forwards.max() > 0.25 and walked > 2 * stopped


def test_the_advisor_flag_names_what_it_cannot_advise(advisor_files, capsys):
    always = str(advisor_files["always"])
    # Trained on RMA's gait, asked to advise Raibert's: it runs, and says so.
    assert runtime.load_advisor(advisor_files["rma"], robot="a1").controller == "rma"
    eval_cli.setup(eval_cli._parser().parse_args([*FLAGS, "--advisor", str(advisor_files["rma"])]))
    assert "trained on the rma walker's proprioception" in capsys.readouterr().err
    kinematic = [a if a != "dynamic" else "kinematic" for a in FLAGS]
    with pytest.raises(ValueError, match="needs --sim dynamic"):
        eval_cli.setup(eval_cli._parser().parse_args([*kinematic, "--advisor", always]))
    spot = [a if a != "a1" else "spot" for a in FLAGS]
    with pytest.raises(ValueError, match="advises 'a1', not 'spot'"):
        eval_cli.setup(eval_cli._parser().parse_args([*spot, "--advisor", always]))
    with pytest.raises(ValueError, match="no advisor weights"):
        eval_cli.setup(eval_cli._parser().parse_args([*FLAGS, "--advisor", "/nonexistent.msgpack"]))
