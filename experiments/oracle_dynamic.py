"""The geodesic oracle in the MJX backend: is dynamic PointNav solvable?

    python experiments/oracle_dynamic.py ROBOT NUM_VAL_SCENES [CONTROLLER]

Runs every episode of the first NUM_VAL_SCENES val scenes once with the scripted oracle
(``legnav_jax.tasks.oracle``), all in parallel, and prints success, SPL, falls,
collision steps and episode length.
"""

import sys

import jax
import jax.numpy as jnp

from legnav_jax.tasks.oracle import oracle_action
from legnav_jax.tasks.pointnav import PointNavConfig, make_env


def main(robot: str, num_scenes: int, controller: str = "raibert") -> None:
    config = PointNavConfig(robot=robot, sim="dynamic", controller=controller, split="val",
                            num_scenes=num_scenes)
    env, params = make_env(config)
    num_episodes = params.episodes.start_geodesic.shape[0]

    def one(episode):
        state = env.reset_to(params, jax.random.key(episode), episode)

        def step(carry, _):
            state, finished = carry
            new = env.step(params, state, oracle_action(env, params, state))
            new = jax.tree_util.tree_map(lambda a, b: jnp.where(finished, a, b), state, new)
            return (new, finished | new.done), None

        (state, _), _ = jax.lax.scan(step, (state, jnp.zeros((), bool)), None,
                                     length=env.robot.nav.max_steps)
        return state.metrics

    m = jax.device_get(jax.jit(jax.vmap(one))(jnp.arange(num_episodes, dtype=jnp.int32)))
    print(f"{robot}/{controller}, {num_episodes} val episodes: success {m.success.mean():.3f}, "
          f"SPL {m.spl.mean():.3f}, fell {m.fell.mean():.3f}, "
          f"collision steps/episode {m.collisions.mean():.2f}, "
          f"length {m.episode_length.mean():.1f}")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), *sys.argv[3:4])
