"""Shared fixtures of the agent tests: a tiny PPO config and network on the toy env, jitted
once."""

from __future__ import annotations

import dataclasses

import pytest

from legnav_jax import parallel, train
from legnav_jax.agents import networks, ppo
from legnav_jax.envs import toy

TOY_ACTIONS = 3
"""The toy env's action size."""

TINY_NETWORK = networks.NetworkConfig(
    cnn_features=(8, 8),
    cnn_kernels=(3, 3),
    cnn_strides=(1, 1),
    visual_size=32,
    embed_size=16,
    core_size=32,
)
TINY = ppo.PPOConfig(num_envs=32, rollout_length=32, num_minibatches=2, learning_rate=1e-3)
TINY_NET = networks.make_network(TINY_NETWORK, TOY_ACTIONS)

MICRO = dataclasses.replace(
    train.preset("cpu", "toy")["ppo"], num_envs=8, rollout_length=8, num_epochs=2
)
MICRO_NETWORK = dataclasses.replace(train.CPU_NETWORK, core_size=16)
MICRO_NET = networks.make_network(MICRO_NETWORK, TOY_ACTIONS)
"""Smallest config and network; equal to the train CLI's ``--preset cpu --num-envs 8
--rollout-length 8 --num-epochs 2 --core-size 16``, so CLI and checkpoint tests share one
compilation."""


@pytest.fixture(scope="session")
def micro_config():
    return MICRO


@pytest.fixture(scope="session")
def micro_network():
    return MICRO_NET


@pytest.fixture(scope="session")
def tiny_config():
    return TINY


@pytest.fixture(scope="session")
def tiny_network():
    return TINY_NET


@pytest.fixture(scope="session")
def toy_env():
    return toy.make_env()


@pytest.fixture(scope="session")
def mesh():
    return parallel.make_mesh()


@pytest.fixture(scope="session")
def tiny_init(toy_env, mesh):
    env, _ = toy_env
    return ppo.make_init(TINY, env, TINY_NET, mesh)


@pytest.fixture(scope="session")
def tiny_step(toy_env, mesh):
    env, _ = toy_env
    return ppo.make_train_step(TINY, env, TINY_NET, mesh)
