"""End-to-end PPO training throughput: env steps/s of rollout + update, and compile time.

``python -m legnav_jax.bench ppo [--env pointnav --robot spot] [--num-envs 1024,4096]
[--rollout-length 128] [--iterations 5] [--core-size 256] [--core mlp --encoder flat ...]
[--precision float32,tf32,bf16] [--depth 32x24,64x48] [--profile DIR]``

Each row times whole training iterations (one jitted call: the rollout scan, GAE and
all epoch/minibatch updates), data parallel over every local device, after a first call
that compiles. The same iteration's rollout alone is timed too, so the share of the
update is visible. Sizes default to the train command's device preset.

``--breakdown`` also times the parts of one gradient step on one real minibatch (one
device): the whole step (loss, gradient, Adam), the depth CNN's forward + backward, and
the LSTM recurrence + heads' forward + backward, so the update's cost can be placed.

``--flops`` adds XLA's FLOP count of the update and of the rollout's policy, and the
TFLOP/s the update achieved, and its share of the card's peak for the network's
precision (:data:`legnav_jax.bench.common.PEAK_TFLOPS`; null on a card not listed);
``--count-only`` only counts, so a CPU can count a GPU preset (``--preset gpu
--count-only``).

``--precision`` and ``--depth`` take lists: one row per (num_envs, depth, precision); the
FLOPs are counted once per (num_envs, depth), on the float32 network (the same arithmetic
in every precision), and the JSON is rewritten after every row. Every row reports the
device bytes of the compiled training iteration (XLA's buffer assignment) and the
allocator's high-water mark so far (``peak_bytes_in_use``, GPU only; it covers the rows
before too, so it only grows down the table).

``--profile DIR`` records one more timed iteration per row with ``jax.profiler.trace``
(``DIR/<envs>envs_<depth>_<precision>/``, a Perfetto and a Chrome trace) and puts the ten
kernels (on a CPU: XLA ops) that took the most device time, and the ten kinds of them,
into the row and the printout.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import time
from pathlib import Path

import jax
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from legnav_jax import parallel, train
from legnav_jax.agents import minibatch, networks, normalize, policy, ppo, rollout
from legnav_jax.bench import common
from legnav_jax.bench.common import block, device_info, time_compiled, write_result, xla_flops
from legnav_jax.parallel import AXIS
from legnav_jax.tasks import registry as env_registry


def _rollout_only(config: ppo.PPOConfig, env, network, env_params, state: ppo.TrainState, key):
    """The rollout of one iteration, with a checksum so XLA keeps all of it."""
    act = policy.make_inference_fn(network, config.obs_clip)(state.params, state.obs_stats)
    _, transitions, last_value, _ = rollout.rollout(
        rollout.batched_env(env),
        env_params,
        act,
        state.actor,
        key,
        config.rollout_length,
        config.chunk_length,
        AXIS,
    )
    total = transitions.reward.sum() + transitions.value.sum() + last_value.sum()
    return jax.lax.psum(total, AXIS)


def _first_minibatch(
    config: ppo.PPOConfig, env, network, env_params, state: ppo.TrainState, key
) -> minibatch.Minibatch:
    """The first minibatch of one iteration's rollout of ``state`` (one device)."""
    rollout_key, shuffle_key = jax.random.split(key)
    _, experience = ppo.collect_experience(config, env, network, env_params, state, rollout_key)
    indices = minibatch.minibatch_indices(
        shuffle_key, state.actor.policy.start.shape[0], config.num_minibatches, None
    )
    return jax.tree_util.tree_map(lambda x: x[0], minibatch.make_minibatches(experience, indices))


def breakdown(
    config: train.TrainConfig, env, env_params, state: ppo.TrainState, repeats: int = 5
) -> dict:
    """Times of one gradient step and of its parts on the first minibatch of a rollout.

    Returns ms for ``grad_step`` (loss + gradient + Adam), ``encoder`` (CNN and
    embeddings, forward + backward) and ``recurrence`` (LSTM layers and heads, forward +
    backward, including the gradient into the features), and the step's count per
    iteration, ``grad_steps_per_iteration`` (epochs x minibatches).
    """
    cfg = config.ppo
    network = train.make_network(config, env)
    model = network.module
    local = jax.device_get(state)  # one device: plain jit, no mesh
    params, obs_stats = local.params, local.obs_stats

    first = jax.jit(functools.partial(_first_minibatch, cfg, env, network))
    batch = block(first(env_params, local, jax.random.PRNGKey(0)))
    start = batch.transitions.start
    obs = normalize.normalize(obs_stats, batch.transitions.obs, cfg.obs_clip)
    carry = ppo.UpdateCarry(params=params, opt_state=local.opt_state, lr=local.lr)
    grad_step = jax.jit(functools.partial(ppo.update_minibatch, cfg, network, obs_stats, None))

    def encoder_loss(params, obs):
        return model.apply(params, obs, method=networks.ActorCritic.encode).sum()

    def recurrence_loss(params, features):
        out = networks.recurrent_forward(
            model, params, batch.core, features, start, cfg.sequence_unroll
        )
        return out.value.sum() + out.mean.sum()

    features = jax.jit(functools.partial(model.apply, method=networks.ActorCritic.encode))(
        params, obs
    )

    def ms(fn, *args) -> float:  # median of ``repeats`` runs after the compiling one
        return round(1e3 * time_compiled(fn, *args, repeats=repeats)[1], 3)

    return {
        "minibatch_sequences": int(start.shape[1]),
        "grad_steps_per_iteration": cfg.num_epochs * cfg.num_minibatches,
        "grad_step_ms": ms(grad_step, carry, batch),
        "encoder_ms": ms(jax.jit(jax.grad(encoder_loss)), params, obs),
        "recurrence_ms": ms(jax.jit(jax.grad(recurrence_loss, (0, 1))), params, features),
    }


def count_flops(config: train.TrainConfig, env, env_params) -> dict:
    """FLOPs of the update and of the rollout's policy, from XLA's count (compiled only).

    Nothing runs and no state is allocated: the shapes come from ``jax.eval_shape``, so a
    CPU can count a GPU preset. One gradient step's count (loss, gradient, Adam on one
    minibatch, one device) is exact although its LSTM is a loop: XLA counts a loop body
    once, so with ``u`` steps per scan iteration the count is ``outside + u * step``; two
    values of ``u`` give ``step``, and the step runs ``sequence_length`` times. A network
    with a precision is counted in float32: the arithmetic is the same in every
    precision, and the casts that bf16 adds are not the model's work.

    Returns:
      ``grad_step_gflop``; ``update_tflop`` per iteration (x epochs x minibatches);
      ``update_mflop_per_env_step`` (update / (num_envs x rollout_length)); and
      ``policy_mflop_per_env_step``, the rollout's forward pass (CNN, embeddings, LSTM
      step, heads) per environment step, without the environment's own work.
    """
    cfg = config.ppo
    if hasattr(config.network, "precision"):
        config = dataclasses.replace(
            config, network=dataclasses.replace(config.network, precision="float32")
        )
    network = train.make_network(config, env)
    state = jax.eval_shape(
        functools.partial(ppo.init_train_state, cfg, env, network, env_params),
        jax.random.PRNGKey(0),
    )

    batch = jax.eval_shape(
        functools.partial(_first_minibatch, cfg, env, network),
        env_params,
        state,
        jax.random.PRNGKey(1),
    )
    carry = ppo.UpdateCarry(params=state.params, opt_state=state.opt_state, lr=state.lr)

    def grad_step_flops(unroll: int) -> float:
        step_cfg = dataclasses.replace(cfg, sequence_unroll=unroll)
        return xla_flops(
            lambda stats, carry, batch: ppo.update_minibatch(
                step_cfg, network, stats, None, carry, batch
            ),
            state.obs_stats,
            carry,
            batch,
        )

    length = cfg.chunk_length
    once = grad_step_flops(1)
    grad_step = once
    if length > 1:
        unroll = next(u for u in range(2, length + 1) if length % u == 0)
        per_step = (grad_step_flops(unroll) - once) / (unroll - 1)
        grad_step = once + (length - 1) * per_step
    update = grad_step * cfg.num_epochs * cfg.num_minibatches

    def policy_step(params, stats, carry, obs):
        return policy.make_inference_fn(network, cfg.obs_clip)(params, stats)(
            obs, carry, None, True
        )

    forward = xla_flops(
        policy_step, state.params, state.obs_stats, state.actor.policy, state.actor.env_state.obs
    )
    steps = cfg.steps_per_iteration
    return {
        "grad_step_gflop": grad_step / 1e9,
        "update_tflop": update / 1e12,
        "update_mflop_per_env_step": update / steps / 1e6,
        "policy_mflop_per_env_step": forward / cfg.num_envs / 1e6,
    }


def describe(config: train.TrainConfig) -> dict:
    """The fields of a row that say what was measured."""
    cfg = config.ppo
    return {
        "env": config.env,
        "robot": config.robot,
        "sim": config.sim,
        "num_envs": cfg.num_envs,
        "rollout_length": cfg.rollout_length,
        "num_epochs": cfg.num_epochs,
        "num_minibatches": cfg.num_minibatches,
        "core_size": config.network.core_size,
        "core": config.network.core,
        "core_layers": config.network.core_layers,
        "encoder": config.network.encoder,
        "separate_value": config.network.separate_value,
        "precision": getattr(config.network, "precision", None),
        "sequence_unroll": cfg.sequence_unroll,
        "update_unroll": cfg.update_unroll,
        "sequence_length": cfg.chunk_length,
    }


def depth_size(env, env_params) -> str:
    """``"WxH"``, the resolution of the depth image that ``env`` observes."""
    obs = jax.eval_shape(env.reset, env_params, jax.random.PRNGKey(0)).obs
    height, width = obs.depth.shape[-2:]
    return f"{width}x{height}"


def profile_iteration(step, env_params, state, key, directory: Path) -> tuple[object, dict]:
    """One training iteration under ``jax.profiler.trace`` into ``directory``; returns the
    next state and the trace's summary (:func:`~legnav_jax.bench.common.traced_run`)."""
    (state, _), summary = common.traced_run(step, env_params, state, key, directory=directory)
    return state, summary


def measure(
    config: train.TrainConfig,
    iterations: int,
    with_breakdown: bool = False,
    with_flops: bool = False,
    timed: bool = True,
    profile_dir: Path | None = None,
    flops: dict | None = None,
) -> dict:
    """Compile time and steps/s of training iterations and of rollouts alone.

    ``with_flops`` adds :func:`count_flops` and, when timed, the TFLOP/s that the update
    (and, with the breakdown, one gradient step) achieved and its share of the card's
    peak for the network's precision (``update_peak_share``; None for a card without a
    known peak); ``timed=False`` only counts. Timed rows also hold
    ``step_memory_bytes``, the device bytes of the compiled iteration's buffers, and
    ``device_peak_bytes``, the allocator's high-water mark so far (None on a CPU).
    ``profile_dir`` traces one more iteration into a folder of it named after the row
    (:func:`profile_iteration`), summarised into ``row["profile"]``. ``flops``: the
    :func:`count_flops` of this config counted before (e.g. in another precision, which
    counts the same), used instead of counting again.
    """
    row = describe(config)
    env, env_params = train.make_env(config, num_scenes=config.num_scenes)
    row["depth"] = depth_size(env, env_params)
    if with_flops:
        row.update(flops if flops is not None else count_flops(config, env, env_params))
    if not timed:
        return row
    mesh = parallel.make_mesh()
    env_params = jax.device_put(env_params, NamedSharding(mesh, P()))
    network = train.make_network(config, env)
    init, jitted_step = train.compiled(config.ppo, env, network, mesh)
    keys = [jax.random.PRNGKey(i) for i in range(iterations + 2)]

    t0 = time.perf_counter()
    state = block(init(env_params, keys[0]))
    step = jitted_step.lower(env_params, state, keys[0]).compile()
    state, _ = block(step(env_params, state, keys[0]))
    compile_s = time.perf_counter() - t0
    times = []
    for key in keys[1:-1]:
        t0 = time.perf_counter()
        state, metrics = block(step(env_params, state, key))
        times.append(time.perf_counter() - t0)
    times.sort()
    iteration_s = times[len(times) // 2]

    rollout = jax.jit(
        jax.shard_map(
            functools.partial(_rollout_only, config.ppo, env, network),
            mesh=mesh,
            in_specs=(P(), ppo.state_specs(None), P()),
            out_specs=P(),
            check_vma=False,
        )
    )
    # The median of as many rollouts as timed iterations (a single run was once measured
    # at twice the whole iteration's median on a loaded 2-core CPU).
    _, rollout_s = time_compiled(rollout, env_params, state, keys[1], repeats=max(iterations, 3))

    steps = config.ppo.steps_per_iteration
    row.update(
        {
            "devices": len(mesh.devices.flat),
            "compile_s": round(compile_s, 3),
            "iteration_s": round(iteration_s, 4),
            "train_steps_per_s": steps / iteration_s,
            "rollout_steps_per_s": steps / rollout_s,
            "update_share": max(0.0, 1.0 - rollout_s / iteration_s),
            "last_success": float(metrics["episode/success"]),
            "step_memory_bytes": common.compiled_bytes(step),
        }
    )
    if profile_dir is not None:
        where = profile_dir / f"{config.ppo.num_envs}envs_{row['depth']}_{row['precision']}"
        state, row["profile"] = profile_iteration(step, env_params, state, keys[-1], where)
    if with_breakdown:
        row.update(breakdown(config, env, env_params, state))
    row["device_peak_bytes"] = common.device_peak_bytes()
    if with_flops and iteration_s > rollout_s:
        row["update_tflops_achieved"] = row["update_tflop"] / (iteration_s - rollout_s)
        # A network without a precision multiplies at JAX's default precision.
        precision = row["precision"] or networks.STORED_WITHOUT_PRECISION
        peak = common.peak_tflops(device_info()["device_kind"], precision)
        row["peak_tflops"] = peak
        row["update_peak_share"] = row["update_tflops_achieved"] / peak if peak else None
    if with_flops and with_breakdown:  # the gradient step is timed on its own
        row["grad_step_tflops_achieved"] = row["grad_step_gflop"] / row["grad_step_ms"]
    return row


FLOP_FIELDS = (
    "grad_step_gflop",
    "update_tflop",
    "update_mflop_per_env_step",
    "policy_mflop_per_env_step",
)
"""The fields of a row that :func:`count_flops` gives."""


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x]


def _precisions(text: str) -> list[str]:
    chosen = [x for x in text.split(",") if x]
    unknown = [x for x in chosen if x not in networks.PRECISIONS]
    if unknown or not chosen:
        raise argparse.ArgumentTypeError(
            f"precisions are a comma-separated list of {', '.join(networks.PRECISIONS)}, "
            f"got {text!r}"
        )
    return chosen


def _depths(text: str) -> list[tuple[int, int]]:
    return [train.parse_depth(x) for x in text.split(",") if x]


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.bench ppo")
    parser.add_argument(
        "--preset",
        choices=("cpu", "gpu"),
        default=None,
        help="the train command's preset that sizes the defaults (default: the device's)",
    )
    preset, _ = parser.parse_known_args(argv)
    backend = jax.default_backend()
    defaults = train.preset(preset.preset or backend, "pointnav")
    base_ppo = defaults.pop("ppo")
    base_network = defaults.pop("network", networks.NetworkConfig())
    parser.add_argument("--env", default="pointnav", choices=env_registry.names())
    parser.add_argument("--robot", default="spot")
    parser.add_argument("--sim", default="kinematic")
    parser.add_argument("--num-envs", type=_ints, default=[base_ppo.num_envs])
    parser.add_argument("--rollout-length", type=int, default=base_ppo.rollout_length)
    parser.add_argument("--num-minibatches", type=int, default=base_ppo.num_minibatches)
    parser.add_argument("--num-epochs", type=int, default=base_ppo.num_epochs)
    train.add_network_flags(parser)
    parser.add_argument(
        "--precision",
        dest="precisions",
        type=_precisions,
        default=[getattr(base_network, "precision", None)],
        help="comma-separated network precisions, one row each: " + train.PRECISION_HELP,
    )
    parser.add_argument(
        "--depth",
        dest="depths",
        type=_depths,
        default=[(train.TrainConfig.depth_width, train.TrainConfig.depth_height)],
        help="PointNav: comma-separated depth resolutions WIDTHxHEIGHT, one row each",
    )
    parser.add_argument(
        "--sequence-unroll",
        type=int,
        default=base_ppo.sequence_unroll,
        help="LSTM time steps per scan iteration of the update",
    )
    parser.add_argument(
        "--sequence-length",
        type=int,
        default=base_ppo.sequence_length,
        help="time steps of the update's training sequences (truncated BPTT)",
    )
    parser.add_argument(
        "--update-unroll",
        action=argparse.BooleanOptionalAction,
        default=base_ppo.update_unroll,
        help="unroll the update's epoch and minibatch loops",
    )
    parser.add_argument("--num-scenes", type=int, default=defaults.get("num_scenes"))
    parser.add_argument("--iterations", type=int, default=5 if backend == "gpu" else 2)
    parser.add_argument(
        "--breakdown",
        action="store_true",
        help="also time a gradient step and its CNN / LSTM parts",
    )
    parser.add_argument(
        "--flops",
        action="store_true",
        help="also count the update's and the policy's FLOPs (XLA's count) "
        "and the TFLOP/s achieved",
    )
    parser.add_argument(
        "--count-only",
        action="store_true",
        help="only count FLOPs, run nothing (e.g. a GPU preset on a CPU)",
    )
    parser.add_argument(
        "--profile",
        type=Path,
        default=None,
        help="trace one more iteration per row into DIR/<row>/ and list its top-10 kernels",
    )
    parser.add_argument("--out", default=None, help="JSON path (default experiments/results/)")
    args = parser.parse_args(argv)
    if args.profile and args.count_only:
        parser.error("--profile times an iteration; it cannot go with --count-only")

    name = f"ppo_{args.env}"
    if args.count_only:  # counts of a preset, whatever device counted them
        name += f"_flops_{args.preset or backend}"
    rows, counted = [], {}
    variants = [
        (num_envs, depth, precision)
        for num_envs in args.num_envs
        for depth in args.depths
        for precision in args.precisions
    ]
    for num_envs, (width, height), precision in variants:
        ppo_config = dataclasses.replace(
            base_ppo,
            num_envs=num_envs,
            rollout_length=args.rollout_length,
            num_minibatches=args.num_minibatches,
            num_epochs=args.num_epochs,
            sequence_unroll=args.sequence_unroll,
            update_unroll=args.update_unroll,
            sequence_length=args.sequence_length,
        )
        network = train.network_from_args(base_network, args)
        if precision is not None:
            if not hasattr(network, "precision"):
                parser.error(f"--precision: the {network.kind} network has no precision")
            network = dataclasses.replace(network, precision=precision)
        config = train.TrainConfig(
            robot=args.robot,
            env=args.env,
            sim=args.sim,
            num_scenes=args.num_scenes,
            depth_width=width,
            depth_height=height,
            network=network,
            ppo=ppo_config,
        )
        row = measure(
            config,
            args.iterations,
            args.breakdown,
            with_flops=args.flops or args.count_only,
            timed=not args.count_only,
            profile_dir=args.profile,
            flops=counted.get((num_envs, width, height)),
        )
        counted[(num_envs, width, height)] = {k: row[k] for k in FLOP_FIELDS if k in row} or None
        rows.append(row)
        print(json.dumps(row), flush=True)
        # Written after every row, so the rows done survive a run cut short.
        path = write_result(name, {"rows": rows}, args.out)
    print(f"\n{device_info()['device_kind']}: PPO training ({args.env}, {args.robot}, {args.sim})")
    if not args.count_only:
        print(
            f"{'envs':>7} {'T':>5} {'depth':>7} {'precision':>9} {'compile s':>10} "
            f"{'train steps/s':>15} {'rollout steps/s':>16} {'update TFLOP/s':>15} "
            f"{'of peak':>8} {'step GiB':>9} {'peak GiB':>9}"
        )
    for r in rows:
        if not args.count_only:
            print(
                f"{r['num_envs']:>7} {r['rollout_length']:>5} {r['depth']:>7} "
                f"{r['precision']:>9} {r['compile_s']:>10.2f} "
                f"{r['train_steps_per_s']:>15,.0f} {r['rollout_steps_per_s']:>16,.0f} "
                f"{_maybe(r.get('update_tflops_achieved'), '.1f'):>15} "
                f"{_maybe(r.get('update_peak_share'), '.1%'):>8} "
                f"{_maybe(_gib(r['step_memory_bytes']), '.2f'):>9} "
                f"{_maybe(_gib(r['device_peak_bytes']), '.2f'):>9}"
            )
        if "profile" in r:
            print(common.trace_table(r["profile"]))
            print(common.trace_table(r["profile"], "kinds"))
        if "grad_step_ms" in r:
            print(
                f"        gradient step {r['grad_step_ms']:.1f} ms x "
                f"{r['grad_steps_per_iteration']} per iteration "
                f"({r['minibatch_sequences']} sequences x {r['sequence_length']} steps): "
                f"{'CNN' if r['encoder'] == 'cnn' else 'encoder'} fwd+bwd "
                f"{r['encoder_ms']:.1f} ms, {r['core'].upper()}+heads fwd+bwd "
                f"{r['recurrence_ms']:.1f} ms"
            )
        if "update_tflop" in r:
            achieved = r.get("update_tflops_achieved")
            print(
                f"{r['num_envs']:>7} envs x {r['rollout_length']} steps, "
                f"{r['num_epochs']} epochs x {r['num_minibatches']} minibatches: update "
                f"{r['update_tflop']:.2f} TFLOP per iteration "
                f"({r['update_mflop_per_env_step']:.1f} MFLOP per env step, one gradient "
                f"step {r['grad_step_gflop']:.0f} GFLOP); rollout policy "
                f"{r['policy_mflop_per_env_step']:.2f} MFLOP per env step"
                + (f"; update ran at {achieved:.1f} TFLOP/s" if achieved else "")
            )
    print(f"written to {path}")


def _gib(size: int | None) -> float | None:
    return None if size is None else size / 2**30


def _maybe(value: float | None, spec: str) -> str:
    """``value`` formatted, or ``-`` where it is not known."""
    return "-" if value is None else format(value, spec)
