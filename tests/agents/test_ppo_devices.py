"""One CPU device and two give the same PPO update at the same global batch."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import json
import jax
import numpy as np
from legnav_jax import parallel
from legnav_jax.agents import networks, ppo
from legnav_jax.envs import toy

assert len(jax.devices()) == 2, jax.devices()
net = networks.NetworkConfig(cnn_features=(4,), cnn_kernels=(3,), cnn_strides=(2,),
                             visual_size=16, embed_size=8, core_size=16)
env, params = toy.make_env()
report = {}
# The recurrent policy, and brax's feedforward one (a placeholder core state).
for name, network in (("lstm", net),
                      ("flat_mlp", networks.NetworkConfig(encoder="flat", core="mlp",
                                                          core_size=16, core_layers=2))):
    cfg = ppo.PPOConfig(num_envs=8, rollout_length=8, num_minibatches=2, num_epochs=2,
                        learning_rate=1e-3)
    network = networks.make_network(network, env.action_size)
    results = []
    for devices in (jax.devices()[:1], jax.devices()):
        mesh = parallel.make_mesh(devices)
        state = ppo.make_init(cfg, env, network, mesh)(params, jax.random.PRNGKey(0))
        step = ppo.make_train_step(cfg, env, network, mesh)
        for i in range(2):
            state, metrics = step(params, state, jax.random.fold_in(jax.random.PRNGKey(1), i))
        results.append((jax.tree_util.tree_map(np.asarray, state), metrics))
    (one, m1), (two, m2) = results
    leaves = lambda tree: jax.tree_util.tree_leaves(tree)
    diff = max(float(np.max(np.abs(a - b))) for a, b in zip(leaves(one.params),
                                                           leaves(two.params)))
    obs_diff = max(float(np.max(np.abs(a - b))) for a, b in
                   zip(leaves(one.actor.env_state.obs), leaves(two.actor.env_state.obs)))
    report[name] = {"param_diff": diff, "obs_diff": obs_diff,
                    "loss_diff": abs(float(m1["loss/value"]) - float(m2["loss/value"])),
                    "count": [float(m1["episode/count"]), float(m2["episode/count"])]}
print(json.dumps(report))
"""


@pytest.mark.slow
def test_one_and_two_devices_give_the_same_update():
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=flags.strip())
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(report) == {"lstm", "flat_mlp"}
    for result in report.values():
        assert result["param_diff"] < 1e-5, report
        assert result["obs_diff"] < 1e-5, report
        assert result["loss_diff"] < 1e-5, report
        assert result["count"][0] == result["count"][1]
