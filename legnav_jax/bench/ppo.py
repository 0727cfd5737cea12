"""End-to-end PPO training throughput: env steps/s of rollout + update, and compile time.

``python -m legnav_jax.bench ppo [--env pointnav --robot spot] [--num-envs 1024,4096]
[--rollout-length 128] [--iterations 5] [--core-size 256]``

Each row times whole training iterations (one jitted call: the rollout scan, GAE and
all epoch/minibatch updates), data parallel over every local device, after a first call
that compiles. The same iteration's rollout alone is timed too, so the share of the
update is visible. Sizes default to the train command's device preset.

``--breakdown`` also times the parts of one gradient step on one real minibatch (one
device): the whole step (loss, gradient, Adam), the depth CNN's forward + backward, and
the LSTM recurrence + heads' forward + backward, so the update's cost can be placed.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import time

import jax
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from legnav_jax import parallel, train
from legnav_jax.agents import networks, normalize, ppo
from legnav_jax.bench.common import block, device_info, time_compiled, write_result


def _rollout_only(config: ppo.PPOConfig, env, env_params, state: ppo.TrainState, key):
    """The rollout of one iteration, with a checksum so XLA keeps all of it."""
    carry = ppo.RolloutCarry(env_state=state.env_state, core=state.core, start=state.start)
    carry, transitions, last_value, _ = ppo.rollout(
        config, ppo.batched_env(env), ppo.make_model(config, env.action_size), env_params,
        state.params, state.obs_stats, carry, key, ppo.AXIS,
    )
    total = transitions.reward.sum() + transitions.value.sum() + last_value.sum()
    return jax.lax.psum(total, ppo.AXIS)


def breakdown(config: train.TrainConfig, env, env_params, state: ppo.TrainState,
              repeats: int = 5) -> dict:
    """Times of one gradient step and of its parts on the first minibatch of a rollout.

    Returns ms for ``grad_step`` (loss + gradient + Adam), ``encoder`` (CNN and
    embeddings, forward + backward) and ``recurrence`` (LSTM layers and heads, forward +
    backward, including the gradient into the features), and the step's count per
    iteration, ``grad_steps_per_iteration`` (epochs x minibatches).
    """
    cfg = config.ppo
    model = ppo.make_model(cfg, env.action_size)
    num_local = state.start.shape[0]
    local = jax.device_get(state)  # one device: plain jit, no mesh
    params, obs_stats = local.params, local.obs_stats

    @jax.jit
    def first_minibatch(env_params, state, key):
        _, experience = ppo.collect_experience(cfg, env, model, env_params, state, key)
        indices = ppo.minibatch_indices(key, num_local, cfg.num_minibatches, None)
        batches = ppo.make_minibatches(experience, indices)
        return jax.tree_util.tree_map(lambda x: x[0], batches)

    batch = block(first_minibatch(env_params, local, jax.random.PRNGKey(0)))
    obs = normalize.normalize(obs_stats, batch.obs, cfg.obs_clip)
    carry = ppo.UpdateCarry(params=params, opt_state=local.opt_state, lr=local.lr)
    grad_step = jax.jit(functools.partial(ppo.update_minibatch, cfg, model, obs_stats, None))

    def encoder_loss(params, obs):
        return model.apply(params, obs, method=networks.ActorCritic.encode).sum()

    def recurrence_loss(params, features):
        out = networks.recurrent_forward(model, params, batch.core, features, batch.start,
                                         cfg.sequence_unroll)
        return out.value.sum() + out.mean.sum()

    features = jax.jit(functools.partial(model.apply, method=networks.ActorCritic.encode))(
        params, obs)

    def ms(fn, *args) -> float:  # median of ``repeats`` runs after the compiling one
        return round(1e3 * time_compiled(fn, *args, repeats=repeats)[1], 3)

    return {
        "minibatch_sequences": int(batch.start.shape[1]),
        "grad_steps_per_iteration": cfg.num_epochs * cfg.num_minibatches,
        "grad_step_ms": ms(grad_step, carry, batch),
        "encoder_ms": ms(jax.jit(jax.grad(encoder_loss)), params, obs),
        "recurrence_ms": ms(jax.jit(jax.grad(recurrence_loss, (0, 1))), params, features),
    }


def measure(config: train.TrainConfig, iterations: int, with_breakdown: bool = False) -> dict:
    """Compile time and steps/s of training iterations and of rollouts alone."""
    mesh = parallel.make_mesh()
    env, env_params = train.make_env(config, num_scenes=config.num_scenes)
    env_params = jax.device_put(env_params, NamedSharding(mesh, P()))
    init, step = train.compiled(config.ppo, env, mesh)
    keys = [jax.random.PRNGKey(i) for i in range(iterations + 1)]

    t0 = time.perf_counter()
    state = block(init(env_params, keys[0]))
    state, _ = block(step(env_params, state, keys[0]))
    compile_s = time.perf_counter() - t0
    times = []
    for key in keys[1:]:
        t0 = time.perf_counter()
        state, metrics = block(step(env_params, state, key))
        times.append(time.perf_counter() - t0)
    times.sort()
    iteration_s = times[len(times) // 2]

    rollout = jax.jit(jax.shard_map(
        functools.partial(_rollout_only, config.ppo, env),
        mesh=mesh,
        in_specs=(P(), ppo.state_specs(None), P()),
        out_specs=P(),
        check_vma=False,
    ))
    block(rollout(env_params, state, keys[0]))
    t0 = time.perf_counter()
    block(rollout(env_params, state, keys[1]))
    rollout_s = time.perf_counter() - t0

    steps = config.ppo.steps_per_iteration
    parts = breakdown(config, env, env_params, state) if with_breakdown else {}
    return {
        "env": config.env,
        "robot": config.robot,
        "sim": config.sim,
        "num_envs": config.ppo.num_envs,
        "rollout_length": config.ppo.rollout_length,
        "num_epochs": config.ppo.num_epochs,
        "num_minibatches": config.ppo.num_minibatches,
        "core_size": config.ppo.network.core_size,
        "sequence_unroll": config.ppo.sequence_unroll,
        "update_unroll": config.ppo.update_unroll,
        "sequence_length": config.ppo.chunk_length,
        "devices": len(mesh.devices.flat),
        "compile_s": round(compile_s, 3),
        "iteration_s": round(iteration_s, 4),
        "train_steps_per_s": steps / iteration_s,
        "rollout_steps_per_s": steps / rollout_s,
        "update_share": max(0.0, 1.0 - rollout_s / iteration_s),
        "last_success": float(metrics["episode/success"]),
        **parts,
    }


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def main(argv: list[str]) -> None:
    backend = jax.default_backend()
    defaults = train.preset(backend, "pointnav")
    base_ppo = defaults.pop("ppo")
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.bench ppo")
    parser.add_argument("--env", default="pointnav", choices=train.ENVS)
    parser.add_argument("--robot", default="spot")
    parser.add_argument("--sim", default="kinematic")
    parser.add_argument("--num-envs", type=_ints, default=[base_ppo.num_envs])
    parser.add_argument("--rollout-length", type=int, default=base_ppo.rollout_length)
    parser.add_argument("--num-minibatches", type=int, default=base_ppo.num_minibatches)
    parser.add_argument("--num-epochs", type=int, default=base_ppo.num_epochs)
    parser.add_argument("--core-size", type=int, default=base_ppo.network.core_size)
    parser.add_argument("--sequence-unroll", type=int, default=base_ppo.sequence_unroll,
                        help="LSTM time steps per scan iteration of the update")
    parser.add_argument("--sequence-length", type=int, default=base_ppo.sequence_length,
                        help="time steps of the update's training sequences (truncated BPTT)")
    parser.add_argument("--update-unroll", action=argparse.BooleanOptionalAction,
                        default=base_ppo.update_unroll,
                        help="unroll the update's epoch and minibatch loops")
    parser.add_argument("--num-scenes", type=int, default=defaults.get("num_scenes"))
    parser.add_argument("--iterations", type=int, default=5 if backend == "gpu" else 2)
    parser.add_argument("--breakdown", action="store_true",
                        help="also time a gradient step and its CNN / LSTM parts")
    parser.add_argument("--out", default=None, help="JSON path (default experiments/results/)")
    args = parser.parse_args(argv)

    rows = []
    for num_envs in args.num_envs:
        ppo_config = dataclasses.replace(
            base_ppo,
            num_envs=num_envs,
            rollout_length=args.rollout_length,
            num_minibatches=args.num_minibatches,
            num_epochs=args.num_epochs,
            sequence_unroll=args.sequence_unroll,
            update_unroll=args.update_unroll,
            sequence_length=args.sequence_length,
            network=dataclasses.replace(base_ppo.network, core_size=args.core_size),
        )
        config = train.TrainConfig(
            robot=args.robot, env=args.env, sim=args.sim, num_scenes=args.num_scenes,
            ppo=ppo_config,
        )
        row = measure(config, args.iterations, args.breakdown)
        rows.append(row)
        print(json.dumps(row), flush=True)
    path = write_result(f"ppo_{args.env}", {"rows": rows}, args.out)
    print(f"\n{device_info()['device_kind']}: PPO training ({args.env}, {args.robot}, {args.sim})")
    print(f"{'envs':>7} {'T':>5} {'compile s':>10} {'train steps/s':>15} {'rollout steps/s':>16}")
    for r in rows:
        print(f"{r['num_envs']:>7} {r['rollout_length']:>5} {r['compile_s']:>10.2f} "
              f"{r['train_steps_per_s']:>15,.0f} {r['rollout_steps_per_s']:>16,.0f}")
        if "grad_step_ms" in r:
            print(f"        gradient step {r['grad_step_ms']:.1f} ms x "
                  f"{r['grad_steps_per_iteration']} per iteration "
                  f"({r['minibatch_sequences']} sequences x {r['sequence_length']} steps): "
                  f"CNN fwd+bwd {r['encoder_ms']:.1f} ms, "
                  f"LSTM+heads fwd+bwd {r['recurrence_ms']:.1f} ms")
    print(f"written to {path}")
