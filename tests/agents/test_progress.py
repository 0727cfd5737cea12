"""An evaluation's progress on disk: what it writes comes back, and what does not fit is refused."""

from __future__ import annotations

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
