"""experiments/solver_iterations.py counts each environment's solver iterations of a
vmapped MJX step, and leaves MJX as it found it."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import solver

BOXES = """
<mujoco>
  <option iterations="30" tolerance="1e-10"/>
  <worldbody>
    <geom type="plane" size="2 2 0.1"/>
    <body pos="0 0 0.3"><freejoint/><geom type="box" size="0.1 0.1 0.1" mass="1"/></body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def script(experiment_script):
    return experiment_script("solver_iterations.py")


def test_counts_one_value_per_environment_and_solve(script):
    model = mjx.put_model(mujoco.MjModel.from_xml_string(BOXES))
    heights = jnp.asarray([0.3, 0.1, 0.0999])  # in the air, just touching, pressed in
    data = jax.vmap(
        lambda z: mjx.make_data(model).replace(qpos=jnp.asarray([0, 0, z, 1, 0, 0, 0.0]))
    )(heights)
    records = []
    original = solver.jax
    with script.counting(records):
        step = jax.jit(jax.vmap(lambda d: mjx.step(model, d)))
        data = step(data)
        jax.block_until_ready(data)
    assert solver.jax is original
    data = step(data)  # the compiled program keeps counting
    jax.block_until_ready(data)
    counts = np.concatenate(records).reshape(2, 3)
    assert ((counts >= 0) & (counts <= 30)).all()
    # A box in free fall has no constraint to solve; one pressed into the floor needs
    # more iterations than one barely touching it.
    assert counts[0, 0] <= 1
    assert counts[0, 2] > counts[0, 0]
