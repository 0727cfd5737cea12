"""Kinematic PointNav throughput: env steps/s by batch size and depth resolution.

``python -m legnav_jax.bench kinematic [--robot spot] [--batch-sizes 1024,16384]
[--resolutions 32x24,64x48] [--steps 100] [--scenes families:angled,loop]``

Each measurement is one jitted ``lax.scan`` of ``--steps`` auto-resetting, vmapped
PointNav steps on the val scenes (``--scenes``: any scene set ``train`` takes; scenes
with turned boxes or cylinders take the geometry's general path, axis-aligned ones its
fast path), with uniformly random actions and no learning. Every
observation is folded into a checksum carried through the scan, so XLA cannot drop the
depth rendering; the observations are not stored (a policy would consume them in place).
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import jax
import jax.numpy as jnp

from legnav_jax.bench.common import device_info, time_compiled, write_result
from legnav_jax.envs.wrappers import AutoReset, VmapEnv
from legnav_jax.tasks.pointnav import PointNavConfig, make_env


def _rollout_fn(env: VmapEnv, num_steps: int):
    def rollout(params, state, key):
        def body(carry, step_key):
            state, checksum = carry
            actions = jax.random.uniform(
                step_key, (state.reward.shape[0], 3), minval=-1.0, maxval=1.0
            )
            state = env.step(params, state, actions)
            checksum = checksum + jnp.sum(state.obs.depth) + jnp.sum(state.obs.goal)
            return (state, checksum), None

        keys = jax.random.split(key, num_steps)
        (state, checksum), _ = jax.lax.scan(body, (state, jnp.zeros((), jnp.float32)), keys)
        return state, checksum

    return jax.jit(rollout)


def measure(config: PointNavConfig, batch_size: int, num_steps: int, seed: int = 0) -> dict:
    """Steps/s and compile time of one (config, batch size)."""
    env, params = make_env(config)
    batched = VmapEnv(AutoReset(env))
    keys = jax.random.split(jax.random.key(seed), batch_size)
    state = jax.jit(batched.reset)(params, keys)
    rollout = _rollout_fn(batched, num_steps)
    compile_s, run_s = time_compiled(rollout, params, state, jax.random.key(seed + 1))
    return {
        "robot": config.robot,
        "batch_size": batch_size,
        "depth": f"{config.depth_width}x{config.depth_height}",
        "steps": num_steps,
        "compile_s": round(compile_s, 3),
        "run_s": round(run_s, 4),
        "env_steps_per_s": batch_size * num_steps / run_s,
    }


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def _resolutions(text: str) -> list[tuple[int, int]]:
    out = []
    for item in text.split(","):
        w, h = item.lower().split("x")
        out.append((int(w), int(h)))
    return out


def main(argv: list[str]) -> None:
    on_gpu = jax.default_backend() == "gpu"
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.bench kinematic")
    parser.add_argument("--robot", default="spot")
    parser.add_argument(
        "--batch-sizes",
        type=_ints,
        default=_ints("16384,131072,524288" if on_gpu else "256,2048"),
    )
    parser.add_argument(
        "--resolutions",
        type=_resolutions,
        default=_resolutions("32x24,64x48,128x96" if on_gpu else "32x24,64x48"),
    )
    parser.add_argument("--steps", type=int, default=100 if on_gpu else 20)
    parser.add_argument("--split", default="val")
    parser.add_argument("--scenes", default="", help="scene set instead of the shipped split")
    parser.add_argument("--num-scenes", type=int, help="only the first scenes of the split")
    parser.add_argument("--out", default=None, help="JSON path (default experiments/results/)")
    args = parser.parse_args(argv)

    base = PointNavConfig(
        robot=args.robot, split=args.split, scenes=args.scenes, num_scenes=args.num_scenes
    )
    rows = []
    for width, height in args.resolutions:
        config = dataclasses.replace(base, depth_width=width, depth_height=height)
        for batch in args.batch_sizes:
            row = measure(config, batch, args.steps)
            rows.append(row)
            print(json.dumps(row), flush=True)
    where = args.scenes or "shipped"
    path = write_result("kinematic", {"rows": rows, "scenes": where}, args.out)
    print(f"\n{device_info()['device_kind']}: kinematic PointNav ({args.robot}, {where} scenes)")
    print(f"{'depth':>9} {'batch':>9} {'compile s':>10} {'env steps/s':>14}")
    for r in rows:
        print(
            f"{r['depth']:>9} {r['batch_size']:>9} {r['compile_s']:>10.2f} "
            f"{r['env_steps_per_s']:>14,.0f}"
        )
    print(f"written to {path}")
