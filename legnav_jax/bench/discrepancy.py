"""``python -m legnav_jax.bench discrepancy``: actuation-model steps per second of the
base Gaussian and of a full fitted (extended) model.

Each model runs ``steps`` control steps for ``batch`` robots, ``lax.scan`` over steps of
``vmap`` over robots, in one jitted call; this is the cost the kinematic backend pays.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from legnav_jax.actuation import PRESETS, AxisParams, ExtendedModel
from legnav_jax.bench.common import time_compiled, write_result


def full_model() -> ExtendedModel:
    """Every effect on every axis (the most expensive extended model)."""
    p = AxisParams(
        delay=2,
        deadband=0.1,
        saturation=0.4,
        gain=0.9,
        bias=0.01,
        alpha=0.5,
        std0=0.05,
        slope=0.1,
        dof=3.0,
    )
    return ExtendedModel(
        vx=dataclasses.replace(p, coupling=(0.0, 0.1, 0.1), coupling_abs=(0.0, -0.1, -0.1)),
        vy=dataclasses.replace(p, coupling=(0.1, 0.0, 0.1), coupling_abs=(-0.1, 0.0, -0.1)),
        wz=dataclasses.replace(p, coupling=(0.1, 0.1, 0.0), coupling_abs=(-0.1, -0.1, 0.0)),
    )


def rollout_fn(model, batch: int, steps: int):
    """A jitted (key) -> velocities [steps, batch, 3] rollout of ``model``."""

    def one(key):
        k_cmd, k_noise = jax.random.split(key)
        cmds = jax.random.uniform(k_cmd, (steps, 3), jnp.float32, -0.5, 0.5)

        def body(mstate, xs):
            cmd, k = xs
            return model.apply(mstate, cmd, k)

        _, v = jax.lax.scan(body, model.init(), (cmds, jax.random.split(k_noise, steps)))
        return v

    return jax.jit(lambda key: jax.vmap(one)(jax.random.split(key, batch)))


def run(batch: int, steps: int, out: str | None) -> None:
    """Times both models and writes the result JSON."""
    if batch < 1 or steps < 1:
        raise ValueError(f"batch and steps must be >= 1, got {batch}, {steps}")
    key = jax.random.key(0)
    results = {}
    for name, model in (("gaussian", PRESETS["coupled"]), ("extended_full", full_model())):
        compile_s, run_s = time_compiled(rollout_fn(model, batch, steps), key)
        results[name] = {
            "compile_s": compile_s,
            "run_s": run_s,
            "model_steps_per_s": batch * steps / max(run_s, math.ulp(1.0)),
        }
        print(
            f"{name}: {results[name]['model_steps_per_s']:.3g} model steps/s "
            f"(compile {compile_s:.2f} s)"
        )
    path = write_result("discrepancy_apply", {"batch": batch, "steps": steps, **results}, out)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    """``main(argv)`` in the form ``python -m legnav_jax.bench`` expects of a benchmark."""
    import argparse

    p = argparse.ArgumentParser(prog="python -m legnav_jax.bench discrepancy", description=__doc__)
    p.add_argument("--batch", type=int, default=1024, help="robots")
    p.add_argument("--steps", type=int, default=100, help="control steps per robot")
    p.add_argument("--out", default=None, help="result JSON (default experiments/results/)")
    args = p.parse_args(argv)
    run(args.batch, args.steps, args.out)
