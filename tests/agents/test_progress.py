"""An evaluation's progress on disk: what it writes comes back, and what does not fit is refused."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import progress


def _carry(key_seed: int = 0):
    return {
        "state": jnp.arange(6, dtype=jnp.float32).reshape(2, 3),
        "keys": jax.random.split(jax.random.key(key_seed), 2),
        "finished": jnp.array([True, False]),
        "empty": jnp.zeros((2, 0), jnp.float32),
    }


def test_progress_round_trips_arrays_keys_and_results(tmp_path):
    carry = _carry()
    results = [[{"success": np.array([1.0, 0.0])}], [{"success": np.array([0.0, 0.0])}]]
    path = progress.save(
        tmp_path / "p.npz", {"runs": ["a", "b"]}, progress.Progress(0, 7, carry, results)
    )
    back = progress.load(path, {"runs": ["a", "b"]}, jax.eval_shape(lambda: _carry(1)))
    assert (back.seed, back.step) == (0, 7)
    np.testing.assert_array_equal(back.carry["state"], carry["state"])
    np.testing.assert_array_equal(back.carry["finished"], carry["finished"])
    assert back.carry["empty"].shape == (2, 0)
    # the keys are keys again, and the same ones: they draw the same numbers
    np.testing.assert_array_equal(
        jax.random.uniform(back.carry["keys"][1]), jax.random.uniform(carry["keys"][1])
    )
    np.testing.assert_array_equal(back.results[1][0]["success"], results[1][0]["success"])


def test_progress_of_another_evaluation_or_shape_is_refused(tmp_path):
    path = progress.save(tmp_path / "p.npz", {"seeds": 1}, progress.Progress(0, 3, _carry(), [[]]))
    like = jax.eval_shape(_carry)
    with pytest.raises(ValueError, match="another evaluation.*differs in seeds"):
        progress.load(path, {"seeds": 2}, like)
    wider = dict(like, state=jax.ShapeDtypeStruct((2, 4), jnp.float32))
    with pytest.raises(ValueError, match="does not fit"):
        progress.load(path, {"seeds": 1}, wider)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not an evaluation's progress"):
        progress.load(tmp_path / "bad.npz", {"seeds": 1}, like)


def test_an_mjx_data_keeps_its_resume_fields_only(tmp_path):
    import mujoco
    from mujoco import mjx

    from legnav_jax.envs.mjx_robot import RESUME_FIELDS

    xml = """<mujoco><worldbody><geom type="plane" size="2 2 .1"/>
      <body pos="0 0 .3"><freejoint/><geom size=".1"/><site name="s" size=".1"/></body>
      </worldbody><sensor><touch site="s"/></sensor></mujoco>"""
    model = mjx.put_model(mujoco.MjModel.from_xml_string(xml))
    step = jax.jit(jax.vmap(mjx.step, (None, 0)))
    data = jax.vmap(lambda _: mjx.make_data(model))(jnp.arange(3))
    for _ in range(40):  # falls onto the plane: contacts and constraint rows fill in
        data = step(model, data)
    carry = {"data": data, "step": jnp.int32(40)}
    path = progress.save(tmp_path / "p.npz", {}, progress.Progress(0, 40, carry, [[]]))
    back = progress.load(path, {}, jax.eval_shape(lambda: carry)).carry
    for field in RESUME_FIELDS:
        if hasattr(data, field):
            jax.tree_util.tree_map(
                np.testing.assert_array_equal, getattr(back["data"], field), getattr(data, field)
            )
    assert np.any(np.asarray(data.xpos)) and not np.any(back["data"].xpos)  # not kept
    assert jax.tree_util.tree_structure(back) == jax.tree_util.tree_structure(carry)
    # The next step from the restored data is the step from the original.
    jax.tree_util.tree_map(
        np.testing.assert_array_equal,
        jax.device_get(step(model, data).qpos),
        jax.device_get(step(model, jax.device_put(back["data"])).qpos),
    )
    with np.load(path) as saved:
        assert not any(".xpos." in name or "._impl." in name for name in saved.files)
    # A file of format 1 (every leaf in order: a paused evaluation of before) still loads,
    # every field of its Data included.
    leaves = jax.tree_util.tree_leaves(carry)
    header = {"format": 1, "fingerprint": {}, "seed": 0, "step": 40, "seeds_done": [0],
              "metrics": []}  # fmt: skip
    np.savez_compressed(
        tmp_path / "old.npz",
        header=np.frombuffer(json.dumps(header).encode(), np.uint8),
        **{f"carry_{i}": np.asarray(x) for i, x in enumerate(leaves)},
    )
    old = progress.load(tmp_path / "old.npz", {}, jax.eval_shape(lambda: carry)).carry
    jax.tree_util.tree_map(np.testing.assert_array_equal, old, jax.device_get(carry))
