"""Our PPO against brax's PPO on the same environment and the same number of steps.

``python -m legnav_jax.bench brax_ppo [--env pointnav --robot spot] [--total-steps N]
[--num-envs N] [--rollout-length 128] [--preset gpu --count-only]``

Both learners get the same environment (our PointNav or toy env, adapted to brax's
``Env`` interface), the same number of environments, rollout length, minibatches,
epochs, discount, GAE lambda, clip, entropy and gradient-norm settings, and the same
step budget. Differences that remain, and that the JSON records:

* Networks: ours is the CNN + LSTM actor-critic; brax's PPO (``make_ppo_networks``) is
  an MLP over the flattened observation (depth pixels, goal, previous action), with a
  tanh-squashed Gaussian. Brax's vision PPO needs its own pixel-observation layout. So
  that the learners' speed is compared apart from the networks' cost, our PPO also trains
  brax's network (``--ours brax_mlp``: the same MLPs on the same flattened observation;
  our Gaussian's mean is tanh-squashed, the sample clipped by the env, ReLU for brax's
  swish, and only the goal and previous action normalised).
* Resets: brax's ``AutoResetWrapper`` restarts every env slot from the same first
  state forever; the harness supplies a wrapper that draws a new episode on every reset,
  as ours does, so both see the same episode distribution.
* Time limits: the adapter reports only terminations as ``done``; brax's
  ``EpisodeWrapper`` applies the env's step limit and marks it as truncation. Brax then
  masks truncated steps out of GAE and the losses (its default); ours bootstraps them
  from V(final_obs). Brax's ``bootstrap_on_timeout`` adds gamma V(s_t) of the step's
  *first* observation, an approximation we leave off.

brax 0.14.2 calls ``jax.device_put_replicated``, which jax 0.10 removed; the harness
supplies that one function (stacking copies and placing one on each device).

Final success and SPL of both policies are measured by ``legnav_jax.eval`` logic on the
same fixed episodes (the val split for PointNav), with deterministic actions.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import io
import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax import eval as eval_lib
from legnav_jax import train
from legnav_jax.agents import networks
from legnav_jax.agents import policy as policy_lib
from legnav_jax.agents.networks import flatten_observation
from legnav_jax.agents.policy import Act, Agent, PolicyCarry, PolicyStep, memoryless_carry
from legnav_jax.bench import ppo as bench_ppo
from legnav_jax.bench.common import device_info, write_result, xla_flops
from legnav_jax.logging import RunLogger, read_jsonl
from legnav_jax.tasks import registry as env_registry


def device_put_replicated(tree: Any, devices: list[jax.Device]) -> Any:
    """jax < 0.10's ``device_put_replicated``: a leading axis of one copy per device."""
    mesh = jax.sharding.Mesh(np.array(devices), ("replica",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("replica"))

    def replicate(x: Any) -> jax.Array:
        x = jnp.asarray(x)
        return jax.device_put(jnp.broadcast_to(x[None], (len(devices),) + x.shape), sharding)

    return jax.tree_util.tree_map(replicate, tree)


def _install_shims() -> None:
    if not hasattr(jax, "device_put_replicated"):
        jax.device_put_replicated = device_put_replicated


# Brax's PPO policy and value MLPs (its feedforward networks; it has no recurrent policy).
BRAX_HIDDEN_LAYERS = (256, 256)

OUR_NETWORKS = {
    # The paper's kind of policy, the train command's default (the preset's sizes).
    "cnn_lstm": None,
    # Brax's network in our PPO: MLPs of BRAX_HIDDEN_LAYERS on the flattened observation,
    # one for the policy and one for the value. It isolates the learners' own speed from
    # the networks' cost (its forward FLOPs are brax's to within 2%).
    "brax_mlp": networks.NetworkConfig(
        encoder="flat",
        core="mlp",
        core_size=BRAX_HIDDEN_LAYERS[0],
        core_layers=len(BRAX_HIDDEN_LAYERS),
        separate_value=True,
    ),
}
"""Our PPO's networks that ``--ours`` may pick, by name (None: the preset's network)."""
assert len(set(BRAX_HIDDEN_LAYERS)) == 1, "our MLP core has layers of one width"


def brax_network_factory():
    """``make_ppo_networks`` with the MLP sizes this comparison gives brax."""
    from brax.training.agents.ppo import networks as brax_networks

    return functools.partial(
        brax_networks.make_ppo_networks,
        policy_hidden_layer_sizes=BRAX_HIDDEN_LAYERS,
        value_hidden_layer_sizes=BRAX_HIDDEN_LAYERS,
    )


def brax_forward_mflop_per_env_step(env: Any, env_params: Any) -> float:
    """XLA's count of brax's policy + value forward pass on one flattened observation, in
    MFLOP (observation normalisation included; compiled only, nothing runs)."""
    from brax.training.acme import running_statistics

    obs = jax.eval_shape(
        lambda k: flatten_observation(env.reset(env_params, k).obs)[None], jax.random.PRNGKey(0)
    )
    nets = brax_network_factory()(obs.shape[-1], env.action_size)
    stats = running_statistics.init_state(jax.ShapeDtypeStruct(obs.shape[-1:], jnp.float32))
    policy = jax.eval_shape(nets.policy_network.init, jax.random.PRNGKey(1))
    value = jax.eval_shape(nets.value_network.init, jax.random.PRNGKey(2))

    def forward(stats, policy, value, obs):
        return (
            nets.policy_network.apply(stats, policy, obs),
            nets.value_network.apply(stats, value, obs),
        )

    return xla_flops(forward, stats, policy, value, obs) / 1e6


def _brax_classes():
    """The brax adapter and wrapper classes (brax imported only when benchmarking)."""
    from brax.envs.base import Env as BraxEnv
    from brax.envs.base import State as BraxState
    from brax.envs.base import Wrapper as BraxWrapper
    from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

    class NavAdapter(BraxEnv):
        """One of our environments behind brax's ``Env`` interface."""

        def __init__(self, env: Any, params: Any):
            self._env = env
            self._params = params

        def _metrics(self, state) -> dict[str, jax.Array]:
            # Per-step values: EpisodeWrapper sums them over the episode, and success and
            # SPL are non-zero only on an episode's last step.
            return {"success": state.metrics.success, "spl": state.metrics.spl}

        def reset(self, rng: jax.Array) -> BraxState:
            state = self._env.reset(self._params, rng)
            zero = jnp.zeros((), jnp.float32)
            return BraxState(
                pipeline_state=state,
                obs=flatten_observation(state.obs),
                reward=zero,
                done=zero,
                metrics={"success": zero, "spl": zero},
                info={"rng": rng},
            )

        def step(self, state: BraxState, action: jax.Array) -> BraxState:
            inner = self._env.step(self._params, state.pipeline_state, action)
            terminated = inner.done & ~inner.truncated
            return state.replace(
                pipeline_state=inner,
                obs=flatten_observation(inner.obs),
                reward=inner.reward,
                done=terminated.astype(jnp.float32),
                metrics={**state.metrics, **self._metrics(inner)},
            )

        @property
        def observation_size(self) -> int:
            shape = jax.eval_shape(
                lambda k: flatten_observation(self._env.reset(self._params, k).obs),
                jax.random.PRNGKey(0),
            )
            return shape.shape[-1]

        @property
        def action_size(self) -> int:
            return self._env.action_size

        @property
        def backend(self) -> str:
            return "legnav_jax"

    class ResamplingAutoReset(BraxWrapper):
        """Auto-reset that starts a freshly sampled episode (brax's reuses the first)."""

        def step(self, state: BraxState, action: jax.Array) -> BraxState:
            steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"])
            state.info.update(steps=steps)
            state = state.replace(done=jnp.zeros_like(state.done))
            state = self.env.step(state, action)
            keys = jax.vmap(jax.random.split)(state.info["rng"])
            fresh = self.env.reset(keys[:, 1])

            def where_done(new, old):
                done = state.done.reshape(state.done.shape + (1,) * (new.ndim - 1))
                return jnp.where(done > 0, new, old)

            state.info.update(rng=keys[:, 0])
            return state.replace(
                pipeline_state=jax.tree_util.tree_map(
                    where_done, fresh.pipeline_state, state.pipeline_state
                ),
                obs=where_done(fresh.obs, state.obs),
            )

    def wrap(env, episode_length: int, action_repeat: int = 1, randomization_fn=None):
        del randomization_fn
        return ResamplingAutoReset(EpisodeWrapper(VmapWrapper(env), episode_length, action_repeat))

    return NavAdapter, wrap


def brax_agent(policy: Callable[[jax.Array, jax.Array], Any]) -> Agent:
    """A deterministic brax policy (flattened obs, key -> action) as an agent that our
    evaluation loop runs, on the same episodes as ours."""

    def make_policy(env_params: Any, params: Any) -> Act:
        del env_params, params

        def act(obs: Any, carry: PolicyCarry, keys: Any, deterministic: bool = True):
            del keys, deterministic  # made with deterministic=True: the key is not used
            action, _ = policy(flatten_observation(obs), jax.random.PRNGKey(0))
            return carry.replace(start=jnp.zeros_like(carry.start)), PolicyStep.scripted(action)

        return act

    return Agent(params=None, make_policy=make_policy, initial_carry=memoryless_carry)


def evaluate_agent(env: Any, env_params: Any, agent: Agent, episodes: jax.Array) -> Any:
    """Final metrics of ``episodes`` (deterministic actions), as ``legnav_jax.eval`` runs
    them."""
    run = eval_lib.make_evaluator(env, agent, deterministic=True)
    return run(env_params, agent.params, episodes, jax.random.PRNGKey(0))


def _summary(metrics: Any) -> dict[str, float]:
    return {"success": float(jnp.mean(metrics.success)), "spl": float(jnp.mean(metrics.spl))}


def with_network(config: train.TrainConfig, name: str) -> train.TrainConfig:
    """``config`` with our network ``name`` of :data:`OUR_NETWORKS`."""
    network = OUR_NETWORKS[name]
    if network is None:
        return config
    return dataclasses.replace(config, network=network)


def run_ours(config: train.TrainConfig, eval_env, eval_params, episodes) -> dict[str, Any]:
    """Trains with our PPO; returns timing, training curve and final eval."""
    with tempfile.TemporaryDirectory() as tmp:
        logger = RunLogger(tmp, config.total_steps, stream=io.StringIO(), tensorboard=False)
        t0 = time.perf_counter()
        state, _ = train.run(config, Path(tmp) / "run", logger=logger)
        wall = time.perf_counter() - t0
        logger.close()
        records = read_jsonl(Path(tmp) / "metrics.jsonl")
    sps = [r["perf/sps"] for r in records[1:]] or [records[0]["perf/sps"]]
    network = train.make_network(config, eval_env)
    make_policy = policy_lib.make_inference_fn(network, config.ppo.obs_clip)
    agent = Agent(
        params=(state.params, state.obs_stats),
        make_policy=lambda env_params, p: make_policy(*p),
        initial_carry=functools.partial(policy_lib.initial_carry, network),
    )
    final = evaluate_agent(eval_env, eval_params, agent, episodes)
    return {
        "wall_s": wall,
        "first_iteration_s": records[0]["perf/iteration_s"],
        "train_steps_per_s": float(np.median(sps)),
        "env_steps": records[-1]["step"],
        "curve": [
            {
                "step": r["step"],
                "success": r.get("episode/success"),
                "return": r.get("episode/return"),
            }
            for r in records
        ],
        "final": _summary(final),
    }


def run_brax(config: train.TrainConfig, eval_env, eval_params, episodes) -> dict[str, Any]:
    """Trains with brax's PPO on the adapted env; returns the same fields as ours."""
    _install_shims()
    from brax.training.agents.ppo import train as brax_train

    nav_adapter, wrap = _brax_classes()
    env, env_params = train.make_env(config, num_scenes=config.num_scenes)
    p = config.ppo
    curve: list[dict[str, Any]] = []

    def progress(step: int, metrics: dict[str, Any]) -> None:
        curve.append(
            {
                "step": int(step),
                "success": float(metrics.get("eval/episode_success", math.nan)),
                "return": float(metrics.get("eval/episode_reward", math.nan)),
                "sps": float(metrics.get("training/sps", math.nan)),
            }
        )

    network_factory = brax_network_factory()
    t0 = time.perf_counter()
    make_policy, params, _ = brax_train.train(
        environment=nav_adapter(env, env_params),
        num_timesteps=config.total_steps,
        wrap_env_fn=wrap,
        episode_length=env.max_steps,
        num_envs=p.num_envs,
        unroll_length=p.rollout_length,
        batch_size=p.num_envs // p.num_minibatches,
        num_minibatches=p.num_minibatches,
        num_updates_per_batch=p.num_epochs,
        learning_rate=p.learning_rate,
        entropy_cost=p.entropy_coef,
        discounting=p.gamma,
        gae_lambda=p.gae_lambda,
        clipping_epsilon=p.clip_eps,
        max_grad_norm=p.max_grad_norm,
        normalize_observations=True,
        num_evals=3,
        num_eval_envs=min(128, p.num_envs),
        network_factory=network_factory,
        progress_fn=progress,
        seed=config.seed,
    )
    wall = time.perf_counter() - t0
    agent = brax_agent(make_policy(params, deterministic=True))
    final = evaluate_agent(eval_env, eval_params, agent, episodes)
    sps = [c["sps"] for c in curve if math.isfinite(c["sps"])]
    return {
        "wall_s": wall,
        "train_steps_per_s": float(np.median(sps[1:] or sps)) if sps else math.nan,
        "env_steps": config.total_steps,
        "curve": curve,
        "final": _summary(final),
    }


def main(argv: list[str]) -> None:
    backend = jax.default_backend()
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.bench brax_ppo")
    parser.add_argument("--env", default="pointnav", choices=env_registry.names())
    parser.add_argument("--robot", default="spot")
    parser.add_argument(
        "--total-steps", type=int, default=20_000_000 if backend == "gpu" else 40_000
    )
    parser.add_argument("--num-envs", type=int)
    parser.add_argument("--rollout-length", type=int)
    parser.add_argument("--num-scenes", type=int)
    parser.add_argument("--eval-scenes", type=int, help="val scenes to evaluate on (all)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="JSON path (default experiments/results/)")
    parser.add_argument(
        "--preset",
        choices=("cpu", "gpu"),
        default=None,
        help="the train command's preset that sizes the run (default: the device's)",
    )
    parser.add_argument(
        "--ours",
        default="cnn_lstm,brax_mlp",
        help="comma-separated networks our PPO trains, of "
        f"{', '.join(OUR_NETWORKS)} (default both)",
    )
    parser.add_argument(
        "--count-only",
        action="store_true",
        help="only count both networks' forward FLOPs per env step (XLA's count; nothing trains)",
    )
    args = parser.parse_args(argv)
    ours_names = [n for n in args.ours.split(",") if n]
    unknown = [n for n in ours_names if n not in OUR_NETWORKS]
    if unknown or not ours_names:
        parser.error(f"--ours {args.ours!r}: name networks of {', '.join(OUR_NETWORKS)}")

    overrides = train.preset(args.preset or backend, args.env)
    ppo_config = overrides.pop("ppo")
    ppo_config = dataclasses.replace(
        ppo_config,
        num_envs=args.num_envs or ppo_config.num_envs,
        rollout_length=args.rollout_length or ppo_config.rollout_length,
    )
    overrides.update(total_steps=args.total_steps, seed=args.seed, checkpoint_every=10**9)
    if args.num_scenes is not None:
        overrides["num_scenes"] = args.num_scenes
    config = train.TrainConfig(env=args.env, robot=args.robot, ppo=ppo_config, **overrides)
    if args.count_only:
        env, env_params = train.make_env(config, num_scenes=config.num_scenes)
        payload = {
            "env": args.env,
            "robot": args.robot,
            "ours_policy_mflop_per_env_step": bench_ppo.count_flops(config, env, env_params)[
                "policy_mflop_per_env_step"
            ],
            "ours_brax_mlp_policy_mflop_per_env_step": bench_ppo.count_flops(
                with_network(config, "brax_mlp"), env, env_params
            )["policy_mflop_per_env_step"],
            "brax_forward_mflop_per_env_step": brax_forward_mflop_per_env_step(env, env_params),
        }
        path = write_result(
            f"brax_ppo_{args.env}_flops_{args.preset or backend}", payload, args.out
        )
        print(
            f"forward MFLOP per env step: ours (CNN + LSTM) "
            f"{payload['ours_policy_mflop_per_env_step']:.3f}, ours with brax's network "
            f"{payload['ours_brax_mlp_policy_mflop_per_env_step']:.3f}, brax (MLP "
            f"{BRAX_HIDDEN_LAYERS}) {payload['brax_forward_mflop_per_env_step']:.3f}"
        )
        print(f"written to {path}")
        return
    eval_env, eval_params = train.make_env(config, split="val", num_scenes=args.eval_scenes)
    episodes = jnp.arange(eval_env.num_episodes(eval_params), dtype=jnp.int32)

    results: dict[str, Any] = {}
    for name in ours_names:
        key = "ours" if name == "cnn_lstm" else f"ours_{name}"
        run_config = with_network(config, name)
        results[key] = run_ours(run_config, eval_env, eval_params, episodes)
        results[key]["network"] = dataclasses.asdict(run_config.network)
        print(
            f"{key}: {results[key]['train_steps_per_s']:,.0f} steps/s, final "
            f"{results[key]['final']}",
            flush=True,
        )
    results["brax"] = run_brax(config, eval_env, eval_params, episodes)
    print(
        f"brax: {results['brax']['train_steps_per_s']:,.0f} steps/s, final "
        f"{results['brax']['final']}",
        flush=True,
    )
    payload = {
        "env": args.env,
        "robot": args.robot,
        "config": config.to_dict(),
        "eval_episodes": int(episodes.shape[0]),
        **results,
        "notes": "ours: CNN+LSTM; ours_brax_mlp: our PPO with brax's network (policy and "
        "value MLP(256,256) on the flattened obs); brax: MLP(256,256) on flattened "
        "obs, tanh-normal policy; same env, steps, envs, rollout, minibatches, "
        "epochs, gamma, lambda, clip",
    }
    path = write_result(f"brax_ppo_{args.env}", payload, args.out)
    print(
        f"\n{device_info()['device_kind']}: {args.env} {args.robot}, "
        f"{config.total_steps:,} steps, {ppo_config.num_envs} envs"
    )
    print(f"{'':15}{'steps/s':>12}{'wall s':>10}{'success':>10}{'SPL':>8}")
    for name, r in results.items():
        print(
            f"{name:15}{r['train_steps_per_s']:>12,.0f}{r['wall_s']:>10.1f}"
            f"{r['final']['success']:>10.3f}{r['final']['spl']:>8.3f}"
        )
    print(f"written to {path}")
