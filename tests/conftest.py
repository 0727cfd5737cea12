"""Shared test set-up: CPU, float32, deterministic matmuls, a persistent XLA cache.

Most of the suite's time on a CPU is XLA compiling, and several test files (and the
notebook's kernel, a subprocess that inherits these variables) compile the same
programs: JAX's persistent compilation cache in ``.pytest_cache/jax`` shares them between
the pytest workers and keeps them for the next run (at most 2 GB, least recently used
out first, where ``filelock`` is installed, as ``make test`` does). Its keys hold the
program, the jax version and the compile options, so a changed program is compiled
afresh; set ``JAX_COMPILATION_CACHE_DIR`` to use another directory.

XLA:CPU compiles at LLVM optimisation level 1 instead of 2: level 2 spends seconds on the
nested loops of small programs (a [3, 3, 8, 8] truncated-normal initialiser: 2.1 s ->
0.5 s; the tiny network's ``init``, jitted: 8.7 s -> 2.4 s) and runs no faster here (an
A1 MPC walk, 5 x 20 s: compile 37.7 s -> 27.9 s, run 26.3 s -> 21.9 s). Without fast-math
the arithmetic is the same up to rounding: initial parameters are bitwise equal, and a
20 s MJX walk's poses differ by 4e-6 m. XLA:CPU's MLIR fusion emitters are off: the older
emitters compile an MJX program in half the time and ran it no slower (an A1 Raibert walk,
4 x 20 s, in one process on this 2-core CPU beside another test run: compile 7.1-7.2 s
against 13.8-15.9 s, two runs each; the whole suite, 3 workers, cold cache: 1111 s ->
683 s). XLA refuses flags it does not know, so a jax upgrade that drops this one must drop
it here too. A setting of either flag already in ``XLA_FLAGS`` is kept.

MuJoCo renders off screen through EGL (``MUJOCO_GL``, read when mujoco is first imported):
the videos' tests draw on a machine without a display.
"""

import importlib.util
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

os.environ.setdefault("JAX_PLATFORMS", "cpu")
for flag, value in (
    ("xla_backend_optimization_level", "1"),
    ("xla_cpu_use_fusion_emitters", "false"),
):
    if flag not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + f" --{flag}={value}").strip()
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
try:  # jax bounds the cache (LRU) only with filelock, a test dependency, installed
    import filelock  # noqa: F401

    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(2 * 1024**3))  # bytes
except ImportError:
    pass

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_default_matmul_precision", "highest")

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


@pytest.fixture(scope="session")
def experiment_script():
    """``load(path)``: the script at ``experiments/<path>`` as a module, executed afresh
    at each call (a test may change its globals)."""

    def load(path: str):
        spec = importlib.util.spec_from_file_location(Path(path).stem, EXPERIMENTS / path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load


@pytest.fixture(scope="session")
def rma_weights_file(tmp_path_factory):
    """An A1 RMA weights file of untrained networks, as ``python -m legnav_jax.rma train``
    writes."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from legnav_jax.control import rma

    key = jax.random.key(2)
    x, a, c = jnp.zeros((1, 30)), jnp.zeros((1, 12)), jnp.zeros((1, 2))
    weights = {
        "robot": "a1",
        "extrinsics": True,
        "policy_hidden": np.array([128, 128, 128], np.int32),
        "policy": rma.BasePolicy().init(key, x, a, c, jnp.zeros((1, 8))),
        "adaptation": rma.AdaptationModule().init(key, jnp.zeros((1, 50, 42))),
        "normalizer": {
            "mean": {"state": np.zeros(30), "prev_action": np.zeros(12), "command": np.zeros(2)},
            "var": {"state": np.ones(30), "prev_action": np.ones(12), "command": np.ones(2)},
            "clip": 5.0,
        },
        "kp": np.full(12, 20.0, np.float32),
        "kd": np.full(12, 0.5, np.float32),
        "action_scale": np.float32(0.5),
        "standing": np.tile([0.0, 0.9, -1.8], 4).astype(np.float32),
        "command_low": np.array([0.0, -0.6], np.float32),
        "command_high": np.array([1.0, 0.6], np.float32),
    }
    return rma.export(tmp_path_factory.mktemp("rma") / "a1.msgpack", weights)
