"""Actuation noise: Table 2 presets reproduce their means and stds; loading errors."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import noise

DEG = math.pi / 180


@pytest.mark.parametrize(
    "name, mean, std",
    [
        # Rethinking Sim2Real appendix, Table 2 (deg/s converted to rad/s).
        ("coupled", (0.002, -0.004, 0.081 * DEG), (0.054, 0.065, 2.599 * DEG)),
        ("decoupled", (0.002, -0.001, -0.029 * DEG), (0.036, 0.044, 1.468 * DEG)),
        ("none", (0, 0, 0), (0, 0, 0)),
    ],
)
def test_preset_statistics(name, mean, std):
    model = noise.load(name)
    v_cmd = jnp.array([0.3, -0.1, 0.2])
    keys = jax.random.split(jax.random.key(0), 200_000)
    _, v = jax.vmap(lambda k: model.apply(model.init(), v_cmd, k))(keys)
    err = np.asarray(v - v_cmd)
    # Standard error of the mean at n = 2e5 is std / 447: 5 standard errors + float32 slack.
    np.testing.assert_allclose(err.mean(0), mean, atol=5 * max(std) / 447 + 1e-6)
    np.testing.assert_allclose(err.std(0), std, rtol=0.01, atol=1e-6)


def test_json_round_trip(tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps(noise.PRESETS["coupled"].to_dict()))
    assert noise.load(str(path)) == noise.PRESETS["coupled"]


def test_bad_specs(tmp_path):
    with pytest.raises(ValueError, match="unknown noise model 'cuppled'"):
        noise.load("cuppled")
    with pytest.raises(ValueError, match="does not exist"):
        noise.load(str(tmp_path / "missing.json"))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        noise.load(str(bad))
    with pytest.raises(ValueError, match="std must be finite"):
        noise.GaussianNoise(std=(-1.0, 0.0, 0.0))
