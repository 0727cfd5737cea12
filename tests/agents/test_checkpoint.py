"""Checkpoints: resume equals an uninterrupted run; wrong robot / config / files refused."""

from __future__ import annotations

import dataclasses
import io
import shutil

import jax
import numpy as np
import pytest

from legnav_jax import train
from legnav_jax.agents import checkpoint
from legnav_jax.logging import RunLogger


def _config(micro_config, micro_network, iterations, **changes):
    return train.TrainConfig(
        env="toy",
        total_steps=iterations * micro_config.steps_per_iteration,
        checkpoint_every=2,
        network=micro_network.config,
        ppo=micro_config,
        **changes,
    )


def _run(config, run_dir, resume=False):
    logger = RunLogger(run_dir, config.total_steps, stream=io.StringIO(), tensorboard=False)
    state, metrics = train.run(config, run_dir, resume=resume, logger=logger)
    logger.close()
    return jax.tree_util.tree_map(np.asarray, state), metrics


@pytest.fixture(scope="module")
def runs(tmp_path_factory, micro_config, micro_network):
    base = tmp_path_factory.mktemp("runs")
    full, _ = _run(_config(micro_config, micro_network, 4), base / "full")
    _run(_config(micro_config, micro_network, 2), base / "split")
    resumed, _ = _run(_config(micro_config, micro_network, 4), base / "split", resume=True)
    return base, full, resumed


@pytest.mark.slow
def test_resume_continues_exactly(runs):
    base, full, resumed = runs
    assert int(resumed.iteration) == int(full.iteration) == 4
    # Everything, parameters, optimiser, observation statistics, env and recurrent
    # state, matches bit for bit: the key of iteration i depends only on the seed and i.
    jax.tree_util.tree_map(np.testing.assert_array_equal, full, resumed)
    records = (base / "split" / "metrics.jsonl").read_text().splitlines()
    assert len(records) == 4
    assert checkpoint.Checkpointer(base / "split").latest() == 4


@pytest.mark.slow
def test_policy_digest_names_the_policy_bit_for_bit(runs, tmp_path):
    base, _, _ = runs
    full = checkpoint.policy_digest(base / "full", 4)
    assert len(full) == 64 and full == checkpoint.policy_digest(base / "full")  # newest: 4
    assert checkpoint.policy_digest(base / "split", 4) == full  # resumed: the same policy
    assert checkpoint.policy_digest(base / "full", 2) != full  # two iterations earlier
    checkpoint.export_policy(base / "full", tmp_path / "exported")
    assert checkpoint.policy_digest(tmp_path / "exported") == full


@pytest.mark.slow
def test_other_robot_or_incompatible_config_is_refused(runs, micro_config, micro_network):
    base, _, _ = runs
    with pytest.raises(ValueError, match="robot 'spot'.*robot 'a1'"):
        _run(_config(micro_config, micro_network, 6, robot="a1"), base / "split", resume=True)
    wider = dataclasses.replace(micro_config, num_envs=16)
    with pytest.raises(ValueError, match=r"ppo\.num_envs: checkpoint 8, this run 16"):
        _run(_config(wider, micro_network, 6), base / "split", resume=True)
    with pytest.raises(ValueError, match="--resume"):
        _run(_config(micro_config, micro_network, 6), base / "split")


@pytest.mark.slow
def test_an_older_format_still_evaluates_but_does_not_resume(
    runs, tmp_path, micro_config, micro_network
):
    """A format-2 checkpoint (the train state before the actor field) keeps its policy:
    restore_subset reads it, and resuming names the problem and the fix."""
    import glob
    import json

    base, full, _ = runs
    shutil.copytree(base / "full", tmp_path / "old")
    for path in glob.glob(str(tmp_path / "old" / "checkpoints" / "*" / "meta" / "metadata")):
        with open(path) as f:
            meta = json.load(f)
        meta["format"] = 2
        with open(path, "w") as f:
            json.dump(meta, f)
    ckpt = checkpoint.Checkpointer(tmp_path / "old")
    policy, meta = ckpt.restore_subset({"params": full.params, "obs_stats": full.obs_stats})
    ckpt.close()
    assert meta["iteration"] == 4
    jax.tree_util.tree_map(np.testing.assert_array_equal, policy["params"], full.params)
    with pytest.raises(ValueError, match="format 2, this needs format 3; its policy still"):
        _run(_config(micro_config, micro_network, 6), tmp_path / "old", resume=True)


def test_compatibility_check_allows_listed_changes_only():
    meta = {"robot": "spot", "config": {"total_steps": 10, "ppo": {"gamma": 0.99}}}
    checkpoint.check_compatible(
        meta, "spot", {"total_steps": 20, "ppo": {"gamma": 0.99}}, frozenset({"total_steps"})
    )
    with pytest.raises(ValueError, match="ppo.gamma: checkpoint 0.99, this run 0.9"):
        checkpoint.check_compatible(
            meta, "spot", {"total_steps": 10, "ppo": {"gamma": 0.9}}, frozenset()
        )
    # A dotted key allows that field only, not its siblings or a prefix of its name.
    checkpoint.check_compatible(
        meta, "spot", {"total_steps": 10, "ppo": {"gamma": 0.9}}, frozenset({"ppo.gamma"})
    )
    with pytest.raises(ValueError, match="ppo.gamma"):
        checkpoint.check_compatible(
            meta, "spot", {"total_steps": 10, "ppo": {"gamma": 0.9}}, frozenset({"ppo.gam"})
        )


def test_missing_checkpoint_raises(tmp_path):
    with pytest.raises(ValueError, match="no checkpoint"):
        checkpoint.Checkpointer(tmp_path / "empty").read_meta()


@pytest.mark.slow
def test_corrupt_checkpoint_raises(runs, tmp_path):
    base, full, _ = runs
    shutil.copytree(base / "full", tmp_path / "bad")
    step_dir = tmp_path / "bad" / "checkpoints" / "4"
    shutil.rmtree(step_dir / "state")
    with pytest.raises(ValueError, match="unreadable or does not fit"):
        checkpoint.Checkpointer(tmp_path / "bad").restore(full)
    (step_dir / "meta" / "metadata").write_text("not json")
    with pytest.raises(ValueError, match="not a legnav_jax checkpoint"):
        checkpoint.Checkpointer(tmp_path / "bad").read_meta()


def test_zero_size_arrays_round_trip(tmp_path):
    """Simulator states hold zero-size arrays (an MJX state's ``act`` without actuator
    activations), which orbax refuses to write: they come back with their shapes."""
    import jax.numpy as jnp

    state = {"act": jnp.zeros((4, 0)), "qpos": jnp.arange(6.0).reshape(2, 3), "none": jnp.zeros(0)}
    ckpt = checkpoint.Checkpointer(tmp_path / "run")
    ckpt.save(1, state, {"robot": "a1"})
    restored, meta = ckpt.restore(state)
    subset, _ = ckpt.restore_subset({"act": state["act"], "qpos": state["qpos"]})
    ckpt.close()
    assert restored["act"].shape == (4, 0) and restored["none"].shape == (0,)
    np.testing.assert_array_equal(restored["qpos"], state["qpos"])
    assert subset["act"].shape == (4, 0) and meta["iteration"] == 1
