"""``python -m legnav_jax.train``: trains a PointNav policy with PPO.

    python -m legnav_jax.train --robot spot [--sim kinematic --noise coupled
        --controller raibert --total-steps N --num-envs N --run-dir runs/NAME --resume]

The run is sized to the device found: on a GPU thousands of environments and the full
network; on a CPU a small preset (few scenes, small network) that shows learning within
minutes. A config is a frozen dataclass with defaults; flags only override fields. The
host loop only times, logs and checkpoints; each iteration is one jitted call.
``--env toy`` trains on the tiny toy environment instead (seconds on a CPU); environments
are registered in :mod:`legnav_jax.tasks.registry`, the network is built by
:func:`legnav_jax.agents.networks.make_network` and handed to PPO.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from legnav_jax import parallel
from legnav_jax.agents import checkpoint, network_registry, networks
from legnav_jax.agents import ppo as ppo_lib
from legnav_jax.agents.rma import networks as rma_networks
from legnav_jax.envs.factors import RANDOMIZATIONS
from legnav_jax.logging import RunLogger
from legnav_jax.tasks import registry as env_registry

RESUME_MAY_CHANGE = frozenset(
    {
        "total_steps",
        "checkpoint_every",
        "print_every",
        "ppo.sequence_unroll",
        "ppo.update_unroll",
    }
)
"""Config fields a resumed run may change (the loop unrolls change how XLA runs the update,
not its result); any other difference is refused."""

NOISE_MODEL_COPY = "noise_model.json"
"""A run trained with a fitted noise model (``--noise path.json``) keeps a copy of it
under this name in its run directory, so that evaluation still finds it if the file
moves."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
      robot: registered robot name (``legnav_jax.robots.names()``).
      env: a registered environment (``legnav_jax.tasks.registry``): ``pointnav``, or
        ``toy`` (the tiny test environment; ignores robot and sim).
      sim: motion backend, ``kinematic`` or ``dynamic``.
      noise: actuation noise of the kinematic backend (``none``, ``coupled``,
        ``decoupled`` or a model .json).
      controller: low-level controller of the dynamic backend (``raibert``, ``mpc``).
      num_scenes: train on only the first scenes of the split (None: all).
      collision_response: kinematic backend: ``revert`` (the paper's) or ``slide``.
      footprint_shape: kinematic backend: the body collides as its ``box`` or its
        inscribed ``disc`` (a navmesh agent).
      physics: dynamic backend: named MJX numerics (``legnav_jax.envs.physics.PHYSICS``).
      collision_fall_prob: kinematic backend: probability that a step with a collision
        ends in a fall (0: the paper's simulator; see ``experiments/fall_contact.py``).
      randomization: dynamic backend: the named environment-factor randomisation drawn at
        every reset (``legnav_jax.envs.factors.RANDOMIZATIONS``: ``none``, ``seed``).
      measured_model: dynamic backend: a user's MJCF of the robot simulated instead of the
        project's model (the "measured" robot; ``legnav_jax.robot_model.external``);
        "" for the project's.
      model_mapping: the mapping file (TOML) of ``measured_model``; "" to infer it.
      self_collisions: dynamic backend: False keeps a measured model's parts from
        colliding with each other (the project's models have none).
      scenes: PointNav: a user's scenes instead of the shipped splits (a scene ``.npz``,
        a ROS map ``.yaml``, a ``.json`` of shapes, or a folder of them), or
        ``families:a,b``: generated layout families; "": the shipped.
      glass_panes: PointNav: a glass pane (collides, casts no depth) across every
        episode's path (``legnav_jax.scenes.glass``).
      control_dt: PointNav: seconds of motion per action (the paper's 1 s; the episode's
        time limit stays the robot's, in seconds).
      depth_width: PointNav: depth image width, pixels.
      depth_height: PointNav: depth image height, pixels.
      total_steps: environment steps to train for (rounded up to whole iterations).
      seed: seed of parameters, environments and actions.
      checkpoint_every: iterations between periodic checkpoints (a final one is always
        written).
      print_every: iterations between progress lines (every iteration is logged to
        metrics.jsonl and TensorBoard).
      network: the policy and value network's config (its ``kind`` picks the network:
        ``legnav_jax.agents.network_registry``).
      ppo: PPO configuration.
    """

    robot: str = "spot"
    env: str = "pointnav"
    sim: str = "kinematic"
    noise: str = "none"
    controller: str = "raibert"
    num_scenes: int | None = None
    collision_response: str = "revert"
    footprint_shape: str = "box"
    physics: str = "mjx"
    collision_fall_prob: float = 0.0
    randomization: str = "none"
    measured_model: str = ""
    model_mapping: str = ""
    self_collisions: bool = True
    scenes: str = ""
    glass_panes: bool = False
    control_dt: float = 1.0
    depth_width: int = 32
    depth_height: int = 24
    total_steps: int = 100_000_000
    seed: int = 0
    checkpoint_every: int = 50
    print_every: int = 1
    network: Any = networks.NetworkConfig()
    ppo: ppo_lib.PPOConfig = ppo_lib.PPOConfig()

    def __post_init__(self):
        if self.env not in env_registry.names():
            raise ValueError(
                f"unknown env {self.env!r}; use one of {', '.join(env_registry.names())}"
            )
        if self.total_steps < 1:
            raise ValueError(f"total_steps must be >= 1, got {self.total_steps}")
        if not self.control_dt > 0:
            raise ValueError(f"control_dt must be > 0 s, got {self.control_dt}")
        if self.checkpoint_every < 1:
            raise ValueError(f"checkpoint_every must be >= 1, got {self.checkpoint_every}")
        if not 0.0 <= self.collision_fall_prob <= 1.0:
            raise ValueError(
                f"collision_fall_prob is a probability in [0, 1], got {self.collision_fall_prob}"
            )

    @property
    def num_iterations(self) -> int:
        """Training iterations that cover ``total_steps``."""
        return math.ceil(self.total_steps / self.ppo.steps_per_iteration)

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible dict (tuples as lists), as stored in checkpoints."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """Inverse of :meth:`TrainConfig.to_dict` (e.g. a checkpoint's stored config).

    Configs stored before the network left the PPO config (``ppo.network``) read too.
    """
    data = dict(data)
    ppo_data = dict(data.pop("ppo"))
    network_data = data.pop("network", None) or ppo_data.pop("network")
    ppo_data.pop("network", None)
    ppo_data["normalize_fields"] = tuple(ppo_data["normalize_fields"])
    return TrainConfig(
        **data,
        network=network_registry.config_from_dict(network_data),
        ppo=ppo_lib.PPOConfig(**ppo_data),
    )


CPU_NETWORK = networks.NetworkConfig(
    cnn_features=(8, 16),
    cnn_kernels=(5, 3),
    cnn_strides=(2, 2),
    visual_size=64,
    embed_size=16,
    core_size=64,
)
"""Small network of the CPU preset."""


GPU_PRECISION = "bf16"
"""The accelerator preset's network precision, chosen by measurement on one H100
(``experiments/results/precision_spot_h100/``): at 4096 envs the CNN + LSTM trains at
1.53M env steps/s in bf16 against 1.08M in tf32 (JAX's default there) and 0.42M in
float32, and Spot after 30M steps reaches the same val success and SPL in bf16 as in
float32 over 3 training seeds (paired differences -0.003 success, -0.009 SPL, both
inside the seeds' spread). ``--precision`` overrides it."""


def _on_accelerator(backend: str) -> bool:
    return backend in ("gpu", "tpu", "cuda", "rocm")


def _navigation_preset(backend: str, env: str) -> dict[str, Any]:
    """PointNav and the toy env.

    GPU/TPU: 4096 environments, 128-step rollouts (the seed's), the default network, the
    adaptive-KL learning rate (target 0.01, from the seed's 2.5e-4), as legged_gym does
    for massively parallel PPO: a 524k-step batch gives few updates per sample, and a
    fixed 2.5e-4 (tuned for DD-PPO's 32k-step batches) learns slowly there; and 2 epochs
    (DD-PPO's number), not 4: the update is ~90% of an iteration, and on an H100 2 epochs
    train Spot at 1.08M steps/s (4 epochs: 612k) to 98.7% val success, SPL 0.773 in 5 min
    (``experiments/results/spot_kinematic_2epochs_h100/``); PointNav runs 300M steps, about
    those 5 min (2 epochs need more samples: training SPL passes 0.75 at 149M steps). The
    network computes in bf16 (:data:`GPU_PRECISION`).
    CPU: 32 environments, 32-step rollouts, a small network, a higher learning rate and
    (PointNav) 4 scenes, so that learning shows within minutes on two cores; the update's
    loops unrolled (``update_unroll``: XLA:CPU runs convolutions in loops slowly).
    """
    if _on_accelerator(backend):
        gpu = ppo_lib.PPOConfig(
            num_envs=4096, rollout_length=128, num_minibatches=4, num_epochs=2, desired_kl=0.01
        )
        overrides: dict[str, Any] = {
            "ppo": gpu,
            "network": networks.NetworkConfig(precision=GPU_PRECISION),
        }
        if env == "pointnav":
            overrides["total_steps"] = 300_000_000
        return overrides
    cpu = ppo_lib.PPOConfig(
        num_envs=32,
        rollout_length=32,
        num_minibatches=2,
        learning_rate=1e-3,
        update_unroll=True,
    )
    overrides = {
        "ppo": cpu,
        "network": CPU_NETWORK,
        "total_steps": 1_000_000,
        "checkpoint_every": 50,
    }
    if env == "pointnav":
        overrides["num_scenes"] = 4
    else:
        overrides["total_steps"] = 40_000
    return overrides


LOCOMOTION_FIELDS = ("state", "prev_action", "command", "privileged")
"""Observation fields the locomotion policy normalises (all of them)."""


def _locomotion_preset(backend: str, env: str) -> dict[str, Any]:
    """The RMA walking policy (phase 1), with the seed's randomisation.

    GPU/TPU: 4096 environments x 20 steps = 81,920 samples per iteration, the seed's
    batch of 80,000, in its 4 minibatches; 5 epochs (legged_gym's), the adaptive-KL
    learning rate from 1e-3, gamma 0.99 over 0.01 s steps (a 1 s horizon: tracking a
    command is a short-horizon task); 300M steps, a quarter of the seed's 1.2B (Playground
    trains Go1 to track commands in 200M). CPU: 32 environments x 20 steps, so the tests
    and a smoke run compile and step.
    """
    del env
    network = rma_networks.RMANetworkConfig()
    common = dict(
        rollout_length=20,
        num_minibatches=4,
        num_epochs=5,
        learning_rate=1e-3,
        entropy_coef=0.005,
        normalize_fields=LOCOMOTION_FIELDS,
    )
    if _on_accelerator(backend):
        ppo = ppo_lib.PPOConfig(num_envs=4096, desired_kl=0.01, **common)
        return {
            "ppo": ppo,
            "network": network,
            "total_steps": 300_000_000,
            "randomization": "seed",
            "checkpoint_every": 200,
            "print_every": 20,
        }
    ppo = ppo_lib.PPOConfig(num_envs=32, update_unroll=True, **common)
    return {
        "ppo": ppo,
        "network": network,
        "total_steps": 20_480,
        "randomization": "seed",
        "checkpoint_every": 50,
    }


def paper_preset(backend: str) -> dict[str, Any]:
    """*Rethinking Sim2Real*'s own training setup (appendix 5.1), so that its step budgets
    (12M, 25M, 50M: Table 3) mean what they meant there: 64 environments x 128-step
    rollouts, the fixed Adam learning rate 2.5e-4 (no adaptive KL), :class:`PPOConfig`'s
    other defaults and the default network (in :data:`GPU_PRECISION` on an accelerator,
    where it learns as float32 does), for 50M steps. On a CPU the update's loops are
    unrolled (the same result, faster there)."""
    on_accelerator = _on_accelerator(backend)
    return {
        "ppo": ppo_lib.PPOConfig(update_unroll=not on_accelerator),
        "network": networks.NetworkConfig(
            **({"precision": GPU_PRECISION} if on_accelerator else {})
        ),
        "total_steps": 50_000_000,
    }


PRESETS = {
    "pointnav": _navigation_preset,
    "toy": _navigation_preset,
    "locomotion": _locomotion_preset,
}
"""Device presets by environment: ``(backend, env) -> field overrides``."""


def preset(backend: str, env: str) -> dict[str, Any]:
    """Field overrides that size a run to the device: ``{"ppo": PPOConfig, ...}`` (and
    ``network``, ``total_steps`` ... where the environment's preset sets them); see
    :data:`PRESETS` for each environment's."""
    if env not in PRESETS:
        raise ValueError(f"no device preset for env {env!r}; add one to train.PRESETS")
    return PRESETS[env](backend, env)


def make_env(config: TrainConfig, split: str = "train", num_scenes: int | None = None):
    """The (env, params) of a run (its registered env); ``split`` and ``num_scenes``
    select PointNav scenes."""
    return env_registry.make(config.env, config, split, num_scenes)


def make_network(config: TrainConfig, env: Any) -> Any:
    """The run's network for ``env``'s actions (its kind's factory, the network PPO is
    handed)."""
    return network_registry.make(config.network, env.action_size)


@functools.lru_cache(maxsize=8)
def compiled(ppo_config: ppo_lib.PPOConfig, env: Any, network: Any, mesh: Any):
    """Jitted (init, train_step) for a config, env, network and mesh, shared within a
    process."""
    return (
        ppo_lib.make_init(ppo_config, env, network, mesh),
        ppo_lib.make_train_step(ppo_config, env, network, mesh),
    )


def checkpoint_meta(config: TrainConfig) -> dict[str, Any]:
    """What a checkpoint records besides the state."""
    return {"robot": config.robot, "env": config.env, "config": config.to_dict()}


def run(
    config: TrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    logger: RunLogger | None = None,
    max_seconds: float | None = None,
) -> tuple[ppo_lib.TrainState, dict[str, float]]:
    """Trains for ``config.total_steps``; returns the final state and last metrics.

    Args:
      config: the run.
      run_dir: where checkpoints, metrics.jsonl and TensorBoard events go.
      resume: continue from the newest checkpoint in ``run_dir`` (exactly: same key
        stream, same observation statistics); without it an existing checkpoint is an
        error, so runs are never overwritten by accident.
      logger: a logger to use (default: one on ``run_dir``).
      max_seconds: wall-clock budget of the training loop (compilation included); the
        run stops after the iteration that exceeds it and writes a final checkpoint, so
        ``--resume`` can continue it later. None: train for ``total_steps``.

    Raises:
      ValueError: resuming a checkpoint of another robot or an incompatible config, or
        starting a new run in a directory that holds one.
    """
    run_dir = Path(run_dir)
    main = parallel.is_main_process()
    own_logger = logger is None
    if logger is None:
        logger = RunLogger(run_dir, config.total_steps, config.print_every, tensorboard=main)
    ckpt = checkpoint.Checkpointer(run_dir)
    try:
        latest = ckpt.latest()
        if resume and latest is not None:
            meta = ckpt.read_meta(latest, formats=(checkpoint.FORMAT_VERSION,))
            if meta.get("env") != config.env:
                raise ValueError(
                    f"checkpoint in {run_dir} is for env {meta.get('env')!r}, this run is for "
                    f"env {config.env!r}"
                )
            # Fields added since the checkpoint was written take their defaults.
            saved = meta.get("config", {})
            try:
                saved = config_from_dict(saved).to_dict()
            except (TypeError, KeyError, ValueError):
                pass  # not a config of this version: check_compatible names the differences
            checkpoint.check_compatible(
                {**meta, "config": saved}, config.robot, config.to_dict(), RESUME_MAY_CHANGE
            )
        elif latest is not None:
            raise ValueError(
                f"{run_dir} already holds a checkpoint (iteration {latest}); pass --resume to "
                "continue it or choose a new --run-dir"
            )

        if main and config.noise.endswith(".json") and Path(config.noise).exists():
            run_dir.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(config.noise, run_dir / NOISE_MODEL_COPY)
        mesh = parallel.make_mesh()
        env, env_params = make_env(config, num_scenes=config.num_scenes)
        env_params = jax.device_put(env_params, NamedSharding(mesh, P()))
        init, step = compiled(config.ppo, env, make_network(config, env), mesh)
        init_key, run_key = jax.random.split(jax.random.PRNGKey(config.seed))
        state = init(env_params, init_key)
        if resume and latest is not None:
            state, _ = ckpt.restore(state, latest)
            logger.message(f"resumed {run_dir} at iteration {latest}")

        steps_per_iteration = config.ppo.steps_per_iteration
        meta = checkpoint_meta(config)
        metrics: dict[str, float] = {}
        iteration = int(state.iteration)
        if main:
            logger.message(
                f"training {config.env} robot={config.robot} sim={config.sim} "
                f"noise={config.noise}: {config.ppo.num_envs} envs x "
                f"{config.ppo.rollout_length} steps on {len(mesh.devices.flat)} "
                f"{jax.devices()[0].platform} device(s), {config.num_iterations} iterations"
            )
        started = time.perf_counter()
        saved = iteration
        while iteration < config.num_iterations:
            if max_seconds is not None and time.perf_counter() - started > max_seconds:
                if main:
                    logger.message(
                        f"stopping at iteration {iteration}: the {max_seconds:.0f} s budget "
                        "is spent (--resume continues)"
                    )
                break
            t0 = time.perf_counter()
            state, device_metrics = step(env_params, state, jax.random.fold_in(run_key, iteration))
            metrics = {k: float(v) for k, v in jax.device_get(device_metrics).items()}
            elapsed = time.perf_counter() - t0
            metrics["perf/sps"] = steps_per_iteration / elapsed
            metrics["perf/iteration_s"] = elapsed
            iteration += 1
            if main:
                logger.log(iteration, iteration * steps_per_iteration, metrics)
            if iteration % config.checkpoint_every == 0 or iteration == config.num_iterations:
                ckpt.save(iteration, state, meta)
                saved = iteration
        if saved != iteration:
            ckpt.save(iteration, state, meta)
    finally:
        ckpt.close()
        if own_logger:
            logger.close()
    return state, metrics


def add_network_flags(p: argparse.ArgumentParser) -> None:
    """The flags that override :class:`~legnav_jax.agents.networks.NetworkConfig` fields
    (None where not given), shared by ``train`` and ``bench ppo``."""
    p.add_argument("--core-size", type=int, help="LSTM hidden size (MLP core: layer width)")
    p.add_argument("--core-layers", type=int, help="LSTM layers (MLP core: dense layers)")
    p.add_argument(
        "--core",
        choices=networks.CORES,
        help="recurrent (lstm, the default) or feedforward (mlp) policy core",
    )
    p.add_argument(
        "--encoder",
        choices=networks.ENCODERS,
        help="depth CNN (cnn, the default), a ResNet-style depth encoder (resnet, as the "
        "authors' ResNet-18; --resnet-blocks per stage) or the raw flattened observation "
        "(flat; needs --core mlp)",
    )
    p.add_argument(
        "--resnet-blocks", type=int, help="residual blocks per stage of --encoder resnet"
    )
    p.add_argument(
        "--separate-value",
        action=argparse.BooleanOptionalAction,
        help="MLP core: the value head gets its own dense stack (--encoder flat "
        "--core mlp --core-layers 2 --separate-value: brax's PPO network)",
    )
    p.add_argument(
        "--extrinsics",
        action=argparse.BooleanOptionalAction,
        help="RMA (--env locomotion): the base policy reads z = encoder(e_t) (the expert, "
        "the default); --no-extrinsics trains the robust baseline without z",
    )


PRECISION_HELP = (
    "arithmetic of the network's convolutions and matmuls: float32, tf32 (float32 arrays, "
    "TensorFloat32 products on tensor-core GPUs, JAX's default there) or bf16 (bfloat16 "
    "activations; parameters, recurrent state, heads, losses and statistics stay float32)"
)


def parse_depth(text: str) -> tuple[int, int]:
    """``"64x48"`` -> (64, 48): a depth resolution, width x height in pixels."""
    try:
        width, height = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"depth resolution is WIDTHxHEIGHT in pixels, e.g. 64x48, got {text!r}"
        ) from None
    return width, height


def network_from_args(network: Any, args: argparse.Namespace) -> Any:
    """``network`` with the fields that :func:`add_network_flags`' flags gave, and
    ``--precision`` where ``args`` has it (train's one value; ``bench ppo`` takes a list
    and sets each row's itself).

    Raises:
      ValueError: a flag of another kind of network than ``network``'s.
    """
    flags = {
        "actor_critic": {
            "core_size": args.core_size,
            "core_layers": args.core_layers,
            "core": args.core,
            "encoder": args.encoder,
            "resnet_blocks": getattr(args, "resnet_blocks", None),
            "separate_value": args.separate_value,
            "precision": getattr(args, "precision", None),
        },
        "rma": {"extrinsics": getattr(args, "extrinsics", None)},
    }
    for kind, values in flags.items():
        given = [k for k, v in values.items() if v is not None]
        if kind != network.kind and given:
            raise ValueError(
                f"--{given[0].replace('_', '-')} is a flag of the {kind} network; this run's "
                f"network is {network.kind}"
            )
    overrides = {k: v for k, v in flags.get(network.kind, {}).items() if v is not None}
    return dataclasses.replace(network, **overrides)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m legnav_jax.train", description=__doc__.split("\n")[0]
    )
    p.add_argument("--robot", default=TrainConfig.robot)
    p.add_argument("--env", default=TrainConfig.env, choices=env_registry.names())
    p.add_argument("--sim", default=TrainConfig.sim)
    p.add_argument("--noise", default=TrainConfig.noise)
    p.add_argument("--controller", default=TrainConfig.controller)
    p.add_argument("--total-steps", type=int)
    p.add_argument("--num-envs", type=int)
    p.add_argument("--rollout-length", type=int)
    p.add_argument("--num-minibatches", type=int)
    p.add_argument("--num-epochs", type=int)
    p.add_argument(
        "--sequence-unroll",
        type=int,
        help="LSTM time steps per scan iteration of the update (same result)",
    )
    p.add_argument(
        "--sequence-length",
        type=int,
        help="time steps of the update's training sequences (truncated BPTT; "
        "default the whole rollout)",
    )
    p.add_argument(
        "--update-unroll",
        action=argparse.BooleanOptionalAction,
        help="unroll the update's epoch/minibatch loops (same result; the CPU preset's default)",
    )
    p.add_argument("--learning-rate", type=float)
    p.add_argument("--desired-kl", type=float, help="enable the adaptive-KL learning rate")
    add_network_flags(p)
    p.add_argument("--precision", choices=networks.PRECISIONS, help=PRECISION_HELP)
    p.add_argument(
        "--depth",
        type=parse_depth,
        help="PointNav: depth image resolution WIDTHxHEIGHT (default 32x24)",
    )
    p.add_argument("--num-scenes", type=int)
    p.add_argument(
        "--collision-fall-prob",
        type=float,
        help="kinematic sim: chance that a step with a collision ends in a fall",
    )
    add_implementation_flags(p)
    p.add_argument(
        "--randomize",
        dest="randomization",
        choices=tuple(RANDOMIZATIONS),
        help="dynamic sim: environment factors drawn at every reset (seed: the safety "
        "advisor's friction, payload and terrain ranges)",
    )
    add_measured_model_flags(p)
    add_scenes_flag(p)
    p.add_argument("--seed", type=int, default=TrainConfig.seed)
    p.add_argument("--checkpoint-every", type=int)
    p.add_argument("--print-every", type=int)
    p.add_argument(
        "--preset",
        choices=("auto", "gpu", "cpu", "paper", "none"),
        default="auto",
        help="size the run to the device (auto), force one, train as Rethinking Sim2Real "
        "did (paper: 64 envs x 128 steps, lr 2.5e-4, 50M steps), or use plain defaults",
    )
    p.add_argument("--run-dir", help="default runs/<env>_<robot>_<sim>_<noise>_s<seed>")
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument(
        "--max-minutes",
        type=float,
        help="stop (with a final checkpoint) after this much wall-clock time",
    )
    p.add_argument(
        "--distributed",
        action="store_true",
        help="multi-host: call jax.distributed.initialize() first",
    )
    return p


def add_measured_model_flags(p: argparse.ArgumentParser) -> None:
    """``--measured-model PATH.xml`` and ``--model-mapping MAP.toml``: simulate a user's
    MJCF of the robot in the dynamic backend (``legnav_jax.robot_model.external``)."""
    p.add_argument(
        "--measured-model",
        help="dynamic sim: a user's MJCF of the robot to simulate instead of the project's "
        "model (mapped onto the project's layout; see legnav_jax.robot_model.external)",
    )
    p.add_argument(
        "--model-mapping",
        help="--measured-model: a TOML naming the trunk, legs' joints, feet, standing "
        "pose or torque limits where inference cannot",
    )
    p.add_argument(
        "--no-self-collisions",
        dest="self_collisions",
        action="store_false",
        default=None,
        help="--measured-model: its parts never collide with each other (faster in MJX)",
    )


def add_implementation_flags(p: argparse.ArgumentParser) -> None:
    """``--collision-response``, ``--footprint-shape`` (kinematic) and ``--physics``
    (dynamic): which implementation of a simulator's fidelity runs."""
    from legnav_jax.envs import kinematic, physics
    from legnav_jax.scenes.geometry import FOOTPRINT_SHAPES

    p.add_argument(
        "--collision-response",
        choices=tuple(kinematic.COLLISION_RESPONSES),
        help="kinematic sim: on contact revert the move (the paper's) or slide along the wall",
    )
    p.add_argument(
        "--footprint-shape",
        choices=tuple(FOOTPRINT_SHAPES),
        help="kinematic sim: the body collides as its rectangle (box) or its inscribed "
        "circle (disc, a navmesh agent)",
    )
    p.add_argument(
        "--physics",
        choices=tuple(physics.PHYSICS),
        help="dynamic sim: MJX numerics (mjx: the model's; mjx_fine: half the timestep, "
        "more solver iterations)",
    )


def add_scenes_flag(p: argparse.ArgumentParser) -> None:
    """``--scenes PATH``: a user's scenes instead of the shipped splits."""
    from legnav_jax.scenes.families import FAMILIES

    p.add_argument(
        "--scenes",
        help="PointNav: your own scenes: a scene .npz, a ROS map_server .yaml (with its "
        "image), a .json of shapes, or a folder of them (legnav_jax.scenes.user_maps); or "
        "families:NAME[,NAME...]: generated layout families (legnav_jax.scenes.families: "
        f"{', '.join(FAMILIES)}), mixed round-robin",
    )


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The run config: defaults, then the device preset, then the flags given."""
    if args.preset == "paper":
        if args.env != "pointnav":
            raise ValueError(f"--preset paper is PointNav's setup; env {args.env!r} has none")
        base = paper_preset(jax.default_backend())
    else:
        backend = jax.default_backend() if args.preset == "auto" else args.preset
        base = {} if args.preset == "none" else preset(backend, args.env)
    ppo_config = base.pop("ppo", ppo_lib.PPOConfig())
    ppo_overrides = {
        "num_envs": args.num_envs,
        "rollout_length": args.rollout_length,
        "num_minibatches": args.num_minibatches,
        "num_epochs": args.num_epochs,
        "sequence_unroll": args.sequence_unroll,
        "update_unroll": args.update_unroll,
        "sequence_length": args.sequence_length,
        "learning_rate": args.learning_rate,
        "desired_kl": args.desired_kl,
    }
    ppo_overrides = {k: v for k, v in ppo_overrides.items() if v is not None}
    ppo_config = dataclasses.replace(ppo_config, **ppo_overrides)
    network = network_from_args(base.pop("network", networks.NetworkConfig()), args)
    fields = {
        "robot": args.robot,
        "env": args.env,
        "sim": args.sim,
        "noise": args.noise,
        "controller": args.controller,
        "seed": args.seed,
        "total_steps": args.total_steps,
        "num_scenes": args.num_scenes,
        "collision_fall_prob": args.collision_fall_prob,
        "collision_response": args.collision_response,
        "footprint_shape": args.footprint_shape,
        "physics": args.physics,
        "randomization": args.randomization,
        "measured_model": args.measured_model,
        "model_mapping": args.model_mapping,
        "self_collisions": args.self_collisions,
        "scenes": args.scenes,
        "checkpoint_every": args.checkpoint_every,
        "print_every": args.print_every,
    }
    if args.depth is not None:
        fields["depth_width"], fields["depth_height"] = args.depth
    base.update({k: v for k, v in fields.items() if v is not None})
    return TrainConfig(**base, network=network, ppo=ppo_config)


def main(argv: Sequence[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    parallel.initialize(args.distributed)
    try:
        config = config_from_args(args)
        run_dir = args.run_dir or (
            f"runs/{config.env}_{config.robot}_{config.sim}_{config.noise}_s{config.seed}"
        )
        max_seconds = None if args.max_minutes is None else 60.0 * args.max_minutes
        run(config, run_dir, resume=args.resume, max_seconds=max_seconds)
    except ValueError as e:
        raise SystemExit(f"error: {e}") from e


if __name__ == "__main__":
    main()
