"""``python -m legnav_jax.rma``: trains the RMA walking policy of a robot, both phases.

    python -m legnav_jax.rma train --robot a1 [--run-dir runs/rma_a1]
        [--phase1-minutes 9 --phase2-minutes 4] [--robust] [--resume]

Phase 1 (``<run-dir>/phase1``) trains the base policy and the environment-factor encoder
with PPO on the locomotion task (``python -m legnav_jax.train --env locomotion``, the
seed's randomisation, sized to the device). Phase 2 (``<run-dir>/phase2``) trains the
adaptation module on its own rollouts with both frozen
(:mod:`legnav_jax.agents.rma.adaptation`). Both checkpoint and resume like PointNav runs;
``--resume`` continues whichever phase was cut short. The result is
``<run-dir>/rma_policy.msgpack``: the weights that ``--controller rma`` runs
(:mod:`legnav_jax.control.rma`). ``--robust`` trains the baseline without extrinsics
(phase 1 only; its weights run as the same controller, without adaptation).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import numpy as np
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from legnav_jax import eval as eval_lib
from legnav_jax import parallel, robots, train
from legnav_jax.agents import checkpoint
from legnav_jax.agents.rma import adaptation
from legnav_jax.control import rma
from legnav_jax.logging import RunLogger
from legnav_jax.tasks import locomotion

PHASE1, PHASE2, WEIGHTS = "phase1", "phase2", "rma_policy.msgpack"
"""The run directory's layout."""


def phase1_config(robot: str, backend: str, robust: bool, seed: int) -> train.TrainConfig:
    """Phase 1's run: the locomotion env's device preset, expert or robust network."""
    overrides = train.preset(backend, "locomotion")
    network = dataclasses.replace(overrides.pop("network"), extrinsics=not robust)
    return train.TrainConfig(robot=robot, env="locomotion", seed=seed, network=network, **overrides)


def adaptation_config(backend: str) -> adaptation.AdaptationConfig:
    """Phase 2 sized to the device (the seed's batch on a GPU; 32 x 20 on a CPU)."""
    if backend in ("gpu", "tpu", "cuda", "rocm"):
        return adaptation.AdaptationConfig()
    return adaptation.AdaptationConfig(num_envs=32, iterations=20)


def load_teacher(phase1_dir: Path) -> tuple[Any, train.TrainConfig, Any, Any]:
    """The frozen phase-1 policy of a run: (teacher, config, env, env_params)."""
    config = eval_lib.read_trained_config(phase1_dir)
    if config.network.kind != "rma" or not config.network.extrinsics:
        raise ValueError(
            f"{phase1_dir} is not an RMA expert run (network {config.network}); phase 2 "
            "needs the base policy and encoder of `python -m legnav_jax.rma train`"
        )
    env, env_params = train.make_env(config)
    agent, _ = eval_lib.restore_policy(phase1_dir, None, config, env, env_params)
    network = train.make_network(config, env)
    parts = network.split(agent.params["params"])
    teacher = adaptation.Teacher(
        policy=parts["policy"],
        encoder=parts["encoder"],
        obs_stats=agent.params["obs_stats"],
        policy_hidden=config.network.policy_hidden,
        encoder_hidden=config.network.encoder_hidden,
    )
    return teacher, config, env, env_params


def run_phase2(
    run_dir: Path,
    config: adaptation.AdaptationConfig,
    teacher: Any,
    env: Any,
    env_params: Any,
    robot: str,
    seed: int,
    resume: bool,
    max_seconds: float | None,
    logger: RunLogger | None = None,
) -> tuple[adaptation.AdaptState, dict[str, float]]:
    """Trains the adaptation module for ``config.iterations`` (checkpointed, resumable)."""
    directory = run_dir / PHASE2
    settings = {**dataclasses.asdict(config), "seed": seed}
    meta = {"robot": robot, "env": "locomotion-adaptation", "config": settings}
    mesh = parallel.make_mesh()
    env_params = jax.device_put(env_params, NamedSharding(mesh, P()))
    teacher = jax.device_put(teacher, NamedSharding(mesh, P()))
    init, step = adaptation.make_init(config, env, mesh), adaptation.make_step(config, env, mesh)
    init_key, run_key = jax.random.split(jax.random.PRNGKey(seed))
    state = init(teacher, env_params, init_key)
    ckpt = checkpoint.Checkpointer(directory)
    own_logger = logger is None
    logger = logger or RunLogger(directory, config.iterations * config.steps_per_iteration)
    metrics: dict[str, float] = {}
    try:
        latest = ckpt.latest()
        if latest is not None:
            if not resume:
                raise ValueError(
                    f"{directory} already holds phase 2 (iteration {latest}); "
                    "pass --resume to continue it or choose a new --run-dir"
                )
            checkpoint.check_compatible(
                ckpt.read_meta(latest), robot, settings, frozenset({"iterations"})
            )
            state, _ = ckpt.restore(state, latest)
        it = int(state.iteration)
        started = time.perf_counter()
        while it < config.iterations:
            if max_seconds is not None and time.perf_counter() - started > max_seconds:
                logger.message(f"phase 2 stops at iteration {it}: its time budget is spent")
                break
            t0 = time.perf_counter()
            state, device_metrics = step(
                teacher, env_params, state, jax.random.fold_in(run_key, it)
            )
            metrics = {k: float(v) for k, v in jax.device_get(device_metrics).items()}
            metrics["perf/sps"] = config.steps_per_iteration / (time.perf_counter() - t0)
            it += 1
            logger.log(it, it * config.steps_per_iteration, metrics)
            if it % 100 == 0 or it == config.iterations:
                ckpt.save(it, state, meta)
        if ckpt.latest() != it:
            ckpt.save(it, state, meta)
    finally:
        ckpt.close()
        if own_logger:
            logger.close()
    return state, metrics


def weights_of(
    config: train.TrainConfig,
    env: locomotion.Locomotion,
    policy: Any,
    encoder: Any,
    obs_stats: Any,
    adaptation_params: Any,
) -> dict[str, Any]:
    """The dict :func:`legnav_jax.control.rma.export` writes: what the controller runs
    (base policy, adaptation module, the statistics of their inputs, the PD gains and the
    command ranges), and the encoder with e_t's statistics, so that the expert (true z)
    can be benchmarked from the same file."""
    stats = jax.device_get(obs_stats)
    fields = ("state", "prev_action", "command", "privileged")
    ranges = env.config.commands
    return {
        "robot": config.robot,
        "extrinsics": bool(config.network.extrinsics),
        "policy_hidden": np.asarray(config.network.policy_hidden, np.int32),
        "encoder_hidden": np.asarray(config.network.encoder_hidden, np.int32),
        "policy": jax.device_get(policy),
        "encoder": jax.device_get(encoder) if encoder is not None else {},
        "adaptation": jax.device_get(adaptation_params) if adaptation_params is not None else {},
        "normalizer": {
            "mean": {f: np.asarray(stats.mean[f]) for f in fields},
            "var": {f: np.asarray(stats.var[f]) for f in fields},
            "clip": float(config.ppo.obs_clip),
        },
        "kp": np.asarray(env.gains.kp, np.float32),
        "kd": np.asarray(env.gains.kd, np.float32),
        "action_scale": np.float32(env.gains.action_scale),
        "standing": np.asarray(env.standing, np.float32),
        "command_low": np.asarray([0.0, min(ranges.turn[0], ranges.in_place_turn[0])], np.float32),
        "command_high": np.asarray(
            [env.speed * ranges.forward[1], max(ranges.turn[1], ranges.in_place_turn[1])],
            np.float32,
        ),
    }


def train_rma(
    robot: str,
    run_dir: str | Path,
    *,
    robust: bool = False,
    resume: bool = False,
    seed: int = 0,
    phase1_minutes: float | None = None,
    phase2_minutes: float | None = None,
    phase1_steps: int | None = None,
    phase2_iterations: int | None = None,
    backend: str | None = None,
) -> Path:
    """Both phases (the robust baseline: phase 1 only); returns the weights file."""
    robots.load(robot)
    run_dir = Path(run_dir)
    backend = backend or jax.default_backend()
    config = phase1_config(robot, backend, robust, seed)
    if phase1_steps is not None:
        config = dataclasses.replace(config, total_steps=phase1_steps)
    phase1 = run_dir / PHASE1
    have_phase1 = checkpoint.Checkpointer(phase1)
    done_iterations = have_phase1.latest()
    have_phase1.close()
    if done_iterations is None or (resume and done_iterations < config.num_iterations):
        minutes = None if phase1_minutes is None else 60.0 * phase1_minutes
        train.run(config, phase1, resume=resume, max_seconds=minutes)
    elif not resume:
        raise ValueError(f"{phase1} already holds phase 1; pass --resume or a new --run-dir")
    env, env_params = train.make_env(config)
    if robust:
        agent, _ = eval_lib.restore_policy(phase1, None, config, env, env_params)
        parts = train.make_network(config, env).split(agent.params["params"])
        weights = weights_of(config, env, parts["policy"], None, agent.params["obs_stats"], None)
        return rma.export(run_dir / WEIGHTS, weights)
    teacher, config, env, env_params = load_teacher(phase1)
    adapt_config = adaptation_config(backend)
    if phase2_iterations is not None:
        adapt_config = dataclasses.replace(adapt_config, iterations=phase2_iterations)
    adapt_config = dataclasses.replace(adapt_config, obs_clip=config.ppo.obs_clip)
    max2 = None if phase2_minutes is None else 60.0 * phase2_minutes
    state, _ = run_phase2(
        run_dir, adapt_config, teacher, env, env_params, robot, seed, resume, max2
    )
    weights = weights_of(
        config, env, teacher.policy, teacher.encoder, teacher.obs_stats, state.params
    )
    return rma.export(run_dir / WEIGHTS, weights)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m legnav_jax.rma", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="train phase 1 and phase 2, write the weights")
    t.add_argument("--robot", default="a1", choices=robots.names_with("locomotion"))
    t.add_argument("--run-dir", help="default runs/rma_<robot> (runs/rma_<robot>_robust)")
    t.add_argument(
        "--robust", action="store_true", help="the baseline without extrinsics (phase 1 only)"
    )
    t.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--phase1-minutes", type=float, help="wall-clock budget of phase 1")
    t.add_argument("--phase2-minutes", type=float, help="wall-clock budget of phase 2")
    t.add_argument("--phase1-steps", type=int, help="phase 1's env steps (default the preset's)")
    t.add_argument("--phase2-iterations", type=int, help="phase 2's iterations (default 1000)")
    t.add_argument("--preset", choices=("auto", "gpu", "cpu"), default="auto")
    t.add_argument(
        "--distributed",
        action="store_true",
        help="multi-host: call jax.distributed.initialize() first",
    )
    return p


def main(argv: Sequence[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    parallel.initialize(args.distributed)
    suffix = "_robust" if args.robust else ""
    run_dir = Path(args.run_dir or f"runs/rma_{args.robot}{suffix}")
    try:
        path = train_rma(
            args.robot,
            run_dir,
            robust=args.robust,
            resume=args.resume,
            seed=args.seed,
            phase1_minutes=args.phase1_minutes,
            phase2_minutes=args.phase2_minutes,
            phase1_steps=args.phase1_steps,
            phase2_iterations=args.phase2_iterations,
            backend=None if args.preset == "auto" else args.preset,
        )
    except ValueError as e:
        raise SystemExit(f"error: {e}") from e
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
