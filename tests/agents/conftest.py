"""Shared fixtures of the agent tests: a tiny PPO config on the toy env, jitted once."""

from __future__ import annotations

import pytest

from legnav_jax import parallel
from legnav_jax.agents import networks, ppo
from legnav_jax.envs import toy

TINY_NETWORK = networks.NetworkConfig(
    cnn_features=(8, 8),
    cnn_kernels=(3, 3),
    cnn_strides=(1, 1),
    visual_size=32,
    embed_size=16,
    core_size=32,
)
TINY = ppo.PPOConfig(
    num_envs=32, rollout_length=32, num_minibatches=2, learning_rate=1e-3, network=TINY_NETWORK
)

MICRO = ppo.PPOConfig(
    num_envs=8,
    rollout_length=8,
    num_minibatches=2,
    num_epochs=2,
    learning_rate=1e-3,
    network=networks.NetworkConfig(
        cnn_features=(4,), cnn_kernels=(3,), cnn_strides=(2,), visual_size=16, embed_size=8,
        core_size=16,
    ),
)
"""Smallest config, for tests that compile their own variant of the iteration."""


@pytest.fixture(scope="session")
def micro_config():
    return MICRO


@pytest.fixture(scope="session")
def tiny_config():
    return TINY


@pytest.fixture(scope="session")
def toy_env():
    return toy.make_env()


@pytest.fixture(scope="session")
def mesh():
    return parallel.make_mesh()


@pytest.fixture(scope="session")
def tiny_init(toy_env, mesh):
    env, _ = toy_env
    return ppo.make_init(TINY, env, mesh)


@pytest.fixture(scope="session")
def tiny_step(toy_env, mesh):
    env, _ = toy_env
    return ppo.make_train_step(TINY, env, mesh)
