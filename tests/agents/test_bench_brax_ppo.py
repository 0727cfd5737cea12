"""``python -m legnav_jax.bench brax_ppo --count-only``: both networks' forward FLOPs."""

from __future__ import annotations

import json

import pytest

from legnav_jax.bench import brax_ppo


def test_count_only_counts_brax_mlp_on_the_flattened_observation(tmp_path):
    out = tmp_path / "flops.json"
    brax_ppo.main(["--preset", "gpu", "--num-scenes", "1", "--count-only", "--out", str(out)])
    row = json.loads(out.read_text())
    # 32 x 24 depth pixels, the goal (distance, cos, sin) and the previous action (3).
    obs, actions, (h1, h2) = 24 * 32 + 3 + 3, 3, brax_ppo.BRAX_HIDDEN_LAYERS
    policy = 2 * (obs * h1 + h1 * h2 + h2 * 2 * actions)  # tanh-normal: mean and scale
    value = 2 * (obs * h1 + h1 * h2 + h2)
    # The matmuls, plus biases, activations and the observation normaliser (under 2%).
    assert row["brax_forward_mflop_per_env_step"] == pytest.approx((policy + value) / 1e6, rel=0.02)
    # The paper's CNN + LSTM at the GPU preset costs more than twice brax's MLP.
    assert row["ours_policy_mflop_per_env_step"] > 2 * row["brax_forward_mflop_per_env_step"]
    # Our PPO's copy of brax's network costs what brax's does: the same two MLPs (brax's
    # policy layer has 2 A outputs to our A, and it normalises every input).
    assert row["ours_brax_mlp_policy_mflop_per_env_step"] == pytest.approx(
        row["brax_forward_mflop_per_env_step"], rel=0.02
    )


def test_unknown_network_names_are_refused():
    with pytest.raises(SystemExit):
        brax_ppo.main(["--ours", "cnn_lstm,resnet", "--count-only"])
