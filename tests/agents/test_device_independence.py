"""Per-environment keys and minibatch assignment do not depend on the device count.

A named ``vmap`` axis stands in for the mesh axis: ``axis_index`` is the device number
under it, as under ``shard_map``, so D simulated devices run on one CPU.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.agents import minibatch, rollout

NUM_ENVS = 24
NUM_MINIBATCHES = 4


def _per_device(fn, num_devices: int, key: jax.Array) -> np.ndarray:
    """fn(key, num_local, axis_name) on each of num_devices simulated devices, stacked."""
    num_local = NUM_ENVS // num_devices
    keys = jnp.broadcast_to(key, (num_devices,) + key.shape)
    out = jax.vmap(lambda k: fn(k, num_local, "batch"), axis_name="batch")(keys)
    return np.asarray(out)


@pytest.mark.parametrize("num_devices", [2, 3])
def test_env_keys_match_one_device(num_devices):
    key = jax.random.PRNGKey(7)
    one = np.asarray(rollout.env_keys(key, NUM_ENVS, None))
    split = _per_device(rollout.env_keys, num_devices, key)  # [D, num_local, 2]
    np.testing.assert_array_equal(split.reshape(one.shape), one)
    assert len({tuple(k) for k in one}) == NUM_ENVS  # distinct per environment


def _global_indices(key: jax.Array, num_devices: int) -> np.ndarray:
    """[K, NUM_ENVS / K] global environment indices of every minibatch."""
    num_local = NUM_ENVS // num_devices

    def local(k, n, axis_name):
        return minibatch.minibatch_indices(k, n, NUM_MINIBATCHES, axis_name)

    per_device = _per_device(local, num_devices, key)  # [D, K, num_local / K]
    offsets = (np.arange(num_devices) * num_local)[:, None, None]
    return np.concatenate(list(per_device + offsets), axis=1)


@pytest.mark.parametrize("num_devices", [2, 3, 6])
def test_minibatches_match_one_device(num_devices):
    key = jax.random.PRNGKey(3)
    one = np.asarray(minibatch.minibatch_indices(key, NUM_ENVS, NUM_MINIBATCHES, None))
    assert one.shape == (NUM_MINIBATCHES, NUM_ENVS // NUM_MINIBATCHES)
    np.testing.assert_array_equal(np.sort(one.ravel()), np.arange(NUM_ENVS))
    np.testing.assert_array_equal(_global_indices(key, num_devices), one)


def test_minibatches_reshuffle_with_key():
    a = minibatch.minibatch_indices(jax.random.PRNGKey(0), NUM_ENVS, NUM_MINIBATCHES, None)
    b = minibatch.minibatch_indices(jax.random.PRNGKey(1), NUM_ENVS, NUM_MINIBATCHES, None)
    assert not np.array_equal(np.asarray(a), np.asarray(b))
    # Every minibatch takes exactly one environment from each block of K consecutive ones.
    blocks = np.sort(np.asarray(a) // NUM_MINIBATCHES, axis=1)
    np.testing.assert_array_equal(
        blocks, np.tile(np.arange(NUM_ENVS // NUM_MINIBATCHES), (NUM_MINIBATCHES, 1))
    )
