"""Does the suite catch deliberate bugs? One seeded bug at a time, against the tests that
should see it.

    python experiments/mutation.py [--only NAME ...] [--out experiments/results/mutation_cpu.json]

Each mutation replaces one exact piece of source (it must occur exactly once, so the
list breaks loudly when the code moves), runs the named test files with pytest, and
counts the bug as caught when a test fails (pytest's exit status 1; an error that stops
collection is reported as such, not as a catch). The file is restored afterwards,
whatever happens. Run it in a clean clone: it edits the package in place.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass(frozen=True)
class Mutation:
    """One seeded bug: in ``path``, ``old`` (exactly once) becomes ``new``."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


MUTATIONS = (
    Mutation(
        "spl_without_success",
        "legnav_jax/tasks/pointnav.py",
        "spl = f32(success) * sim.start_geodesic",
        "spl = sim.start_geodesic",
        ("tests/tasks/test_pointnav.py",),
    ),
    Mutation(
        "toy_spl_without_success",
        "legnav_jax/envs/toy.py",
        "spl = success_f * sim.start_distance",
        "spl = sim.start_distance",
        ("tests/envs/test_toy.py",),
    ),
    Mutation(
        "raibert_feedback_sign",
        "legnav_jax/control/raibert.py",
        "v_now * half_stride + params.placement_gain * (v_now - v_des)",
        "v_now * half_stride - params.placement_gain * (v_now - v_des)",
        ("tests/control/test_raibert.py",),
    ),
    Mutation(
        "raibert_no_yaw_rate_hip_motion",
        "legnav_jax/control/raibert.py",
        "return v_xy + wz * jnp.stack([-nominal[:, 1], nominal[:, 0]], -1)",
        "return v_xy + 0.0 * wz * jnp.stack([-nominal[:, 1], nominal[:, 0]], -1)",
        ("tests/control/test_raibert.py",),
    ),
    Mutation(
        "raibert_half_swing_height",
        "legnav_jax/control/raibert.py",
        "lift = jnp.where(stance, 0.0, params.swing_height * jnp.sin(jnp.pi * swing_s))",
        "lift = jnp.where(stance, 0.0, 0.5 * params.swing_height * jnp.sin(jnp.pi * swing_s))",
        ("tests/control/test_raibert.py",),
    ),
    Mutation(
        "mpc_no_leash",
        "legnav_jax/control/mpc.py",
        "dxy = dxy * jnp.minimum(1.0, params.leash[0] / jnp.maximum(dist, 1e-9))",
        "dxy = dxy",
        ("tests/control/test_mpc_controller.py",),
    ),
    Mutation(
        "collision_penalty_sign",
        "legnav_jax/tasks/pointnav.py",
        "collision=scales.collision * f32(motion.collided)",
        "collision=-scales.collision * f32(motion.collided)",
        ("tests/tasks/test_pointnav.py",),
    ),
    Mutation(
        "backward_penalty_on_forward",
        "legnav_jax/tasks/pointnav.py",
        "backward=scales.backward * f32(action[0] < 0)",
        "backward=scales.backward * f32(action[0] > 0)",
        ("tests/tasks/test_pointnav.py",),
    ),
    Mutation(
        "fall_not_terminal",
        "legnav_jax/tasks/pointnav.py",
        "terminated = success | motion.fell | motion.invalid",
        "terminated = success | motion.invalid",
        ("tests/tasks/test_pointnav.py",),
    ),
    Mutation(
        "kinematic_no_revert",
        "legnav_jax/envs/kinematic.py",
        "pose = jnp.where(collided, after_contact, path[-1])",
        "pose = path[-1]",
        ("tests/envs/test_kinematic.py",),
    ),
    Mutation(
        "gae_truncation_from_reset_obs",
        "legnav_jax/agents/losses.py",
        "next_value = jnp.where(truncated, bootstrap_value, next_value)",
        "next_value = next_value",
        ("tests/agents/test_ppo_gae.py",),
    ),
    Mutation(
        "bootstrap_from_the_new_episode",
        "legnav_jax/agents/rollout.py",
        "_, final = act(state.final_obs, after, None, True)",
        "_, final = act(state.obs, after, None, True)",
        ("tests/agents/test_ppo_rollout.py",),
    ),
    Mutation(
        "ppo_clip_too_wide",
        "legnav_jax/agents/losses.py",
        "clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps)",
        "clipped = jnp.clip(ratio, 1.0 - 2 * clip_eps, 1.0 + 2 * clip_eps)",
        ("tests/agents/test_ppo_losses.py",),
    ),
    Mutation(
        "normalizer_ignores_variance",
        "legnav_jax/agents/normalize.py",
        "(getattr(obs, name) - stats.mean[name]) * jax.lax.rsqrt(stats.var[name] + eps)",
        "(getattr(obs, name) - stats.mean[name])",
        ("tests/agents/test_normalize.py",),
    ),
    Mutation(
        "episode_metrics_unweighted",
        "legnav_jax/agents/rollout.py",
        "weight = done.astype(jnp.float32)",
        "weight = jnp.ones_like(done, jnp.float32)",
        ("tests/agents/test_rollout_metrics.py",),
    ),
    Mutation(
        "eval_records_the_last_end",
        "legnav_jax/agents/acting.py",
        "ends = state.done & ~carry.finished",
        "ends = state.done",
        ("tests/agents/test_acting.py",),
    ),
    Mutation(
        "gaussian_noise_ignores_std",
        "legnav_jax/actuation/gaussian.py",
        "return mstate, v_cmd + mean + jnp.asarray(self.std, jnp.float32) * eps",
        "return mstate, v_cmd + mean + 0.0 * eps",
        ("tests/actuation/test_actuation.py",),
    ),
    Mutation(
        "extended_lag_ignored",
        "legnav_jax/actuation/extended.py",
        'response = mstate.response + f32("alpha") * (target - mstate.response)',
        "response = target",
        ("tests/discrepancy/test_model.py",),
    ),
    Mutation(
        "motor_strength_ignored",
        "legnav_jax/envs/mjx_robot.py",
        "return jnp.clip(factors.motor_strength * desired, lo, hi)",
        "return jnp.clip(desired, lo, hi)",
        ("tests/envs/test_mjx_robot.py",),
    ),
    Mutation(
        "payload_shift_sign",
        "legnav_jax/envs/mjx_robot.py",
        "shift = factors.payload * offset / total",
        "shift = -factors.payload * offset / total",
        ("tests/envs/test_mjx_robot.py",),
    ),
    Mutation(
        "terrain_diagonal_flipped",
        "legnav_jax/envs/mjx_robot.py",
        "return jnp.where(fx >= fy, below, above) * factors.terrain_scale",
        "return jnp.where(fx < fy, below, above) * factors.terrain_scale",
        ("tests/envs/test_mjx_robot.py",),
    ),
    Mutation(
        "randomize_ignores_the_range",
        "legnav_jax/envs/mjx_robot.py",
        "return jax.random.uniform(k, shape, jnp.float32, low, high)",
        "return jax.random.uniform(k, shape, jnp.float32, low, low + 0.1 * (high - low))",
        ("tests/envs/test_mjx_robot.py",),
    ),
    Mutation(
        "wilson_interval_too_narrow",
        "legnav_jax/eval.py",
        "half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom",
        "half = 0.5 * z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom",
        ("tests/test_train_cli.py",),
    ),
    Mutation(
        "dynamic_fall_ignores_tilt",
        "legnav_jax/envs/mjx_robot.py",
        "return low | tilted",
        "return low",
        ("tests/envs/test_mjx_robot.py",),
    ),
)


def run(mutation: Mutation) -> dict:
    """Applies ``mutation``, runs its tests, restores the file; returns the outcome."""
    path = ROOT / mutation.path
    source = path.read_text()
    if source.count(mutation.old) != 1:
        raise SystemExit(
            f"{mutation.name}: {mutation.path} holds the mutated text "
            f"{source.count(mutation.old)} times (need exactly once); update the list"
        )
    t0 = time.perf_counter()
    try:
        path.write_text(source.replace(mutation.old, mutation.new))
        out = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:randomly", *mutation.tests],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=False,
        )
    finally:
        path.write_text(source)
    failed = [line for line in out.stdout.splitlines() if line.startswith("FAILED")]
    if out.returncode not in (0, 1):
        raise SystemExit(
            f"{mutation.name}: pytest stopped with status {out.returncode} (not a test "
            f"failure):\n{out.stdout[-2000:]}{out.stderr[-2000:]}"
        )
    return {
        "name": mutation.name,
        "file": mutation.path,
        "tests": list(mutation.tests),
        "caught": out.returncode == 1,
        "failed": failed[:3],
        "seconds": round(time.perf_counter() - t0, 1),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="*", help="mutation names (default all)")
    parser.add_argument("--out", type=Path, default=ROOT / "experiments/results/mutation_cpu.json")
    args = parser.parse_args(argv)
    chosen = [m for m in MUTATIONS if not args.only or m.name in args.only]
    unknown = set(args.only or ()) - {m.name for m in MUTATIONS}
    if unknown:
        parser.error(f"unknown mutations {sorted(unknown)}")
    results = []
    for mutation in chosen:
        result = run(mutation)
        results.append(result)
        print(
            f"{'caught' if result['caught'] else 'MISSED':>7}  {mutation.name}  "
            f"({result['seconds']:.0f} s)",
            flush=True,
        )
    caught = sum(r["caught"] for r in results)
    print(f"{caught} of {len(results)} seeded bugs caught")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"caught": caught, "total": len(results), "runs": results}, indent=2)
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
