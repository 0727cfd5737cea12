"""The functional environment API: State, the motion-backend and env protocols.

A simulator is a function. An environment is a frozen object holding only static
configuration; everything that varies (scenes, episodes, randomised physics) is a pytree
``params`` passed in, so domain randomisation is ``vmap`` over params and nothing large
is baked into a compiled executable as a constant.

    env.reset(params, key) -> State
    env.step(params, state, action) -> State

A motion backend turns a body-velocity command into motion over one control step; the
PointNav task is written once against it and runs on the kinematic or the MJX backend:

    backend.init(bparams, key, boxes, pose) -> bstate
    backend.move(bparams, bstate, v_cmd, key) -> (bstate, Motion)

An environment that runs fixed episodes for evaluation also implements :class:`EvalEnv`
(``reset_to``, ``max_steps``, ``num_episodes``).
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
from flax import struct


@struct.dataclass
class Motion:
    """What one control step of a backend did.

    Attributes:
      pose: [3] body (x, y, yaw) at the end of the step, world frame; m, m, rad.
      collided: [] bool, the body touched an obstacle during the step.
      fell: [] bool, the robot fell (the MJX backend; always False kinematically).
      invalid: [] bool, the simulator produced a non-finite state; the pose returned is
        then the last valid one and the episode must end as a failure.
    """

    pose: jax.Array
    collided: jax.Array
    fell: jax.Array
    invalid: jax.Array


class MotionBackend(Protocol):
    """A simulator of body motion under a velocity command (kinematic or MJX)."""

    def init(self, params: Any, key: jax.Array, boxes: jax.Array, pose: jax.Array) -> Any:
        """Backend state of a robot standing at ``pose`` ([3]) among the obstacle rows
        ``boxes`` ([N, 6], :mod:`legnav_jax.scenes.types`)."""

    def move(
        self, params: Any, bstate: Any, v_cmd: jax.Array, key: jax.Array
    ) -> tuple[Any, Motion]:
        """Moves for one control step under body velocity ``v_cmd`` ([3]: vx, vy, wz)."""

    def pose(self, bstate: Any) -> jax.Array:
        """[3] current body (x, y, yaw)."""

    def factors(self, params: Any, bstate: Any) -> jax.Array:
        """[17] the environment factors the robot is simulated with, as RMA's e_t
        (``legnav_jax.envs.mjx_robot.privileged_factors``): a privileged observation."""


@struct.dataclass
class State:
    """One environment's state after ``reset`` or ``step``.

    Attributes:
      obs: observation pytree (for PointNav a :class:`legnav_jax.tasks.pointnav.NavObs`).
      reward: [] float32 reward of the step that led here (0 after reset).
      done: [] bool, the episode ended at this step (terminated or truncated).
      truncated: [] bool, it ended by the time limit, so a learner bootstraps from
        ``final_obs`` instead of treating the end as terminal.
      final_obs: observation at the end of the step before any auto-reset; equals ``obs``
        unless the AutoReset wrapper replaced ``obs`` by a new episode's first one.
      metrics: task metrics pytree of the current (or, when done, the finished) episode.
      sim: task and backend state, private to the environment.
      key: PRNG key the environment splits for its own randomness.
    """

    obs: Any
    reward: jax.Array
    done: jax.Array
    truncated: jax.Array
    final_obs: Any
    metrics: Any
    sim: Any
    key: jax.Array


class Env(Protocol):
    """A functional environment."""

    def reset(self, params: Any, key: jax.Array) -> State: ...

    def step(self, params: Any, state: State, action: jax.Array) -> State: ...

    @property
    def action_size(self) -> int: ...


class EvalEnv(Env, Protocol):
    """An environment with fixed episodes, which evaluation runs once each."""

    @property
    def max_steps(self) -> int:
        """Steps after which every episode has ended (its time limit)."""

    def num_episodes(self, params: Any) -> int:
        """How many fixed episodes ``params`` holds."""

    def reset_to(self, params: Any, key: jax.Array, episode: jax.Array) -> State:
        """Starts fixed episode number ``episode`` ([] int32)."""


class MotionOptions(Protocol):
    """The options a task passes to a motion-backend factory (``legnav_jax.envs.registry``);
    each backend reads the ones that concern it (PointNavConfig has them all)."""

    noise: str
    """Actuation model of the kinematic backend (a preset name or a model .json)."""
    controller: str
    """Low-level controller of the dynamic backend (a ``control.registry`` name)."""
    control_dt: float
    """Seconds of motion per action, s."""
    collision_response: str
    """Kinematic backend: ``revert`` or ``slide``."""
    footprint_shape: str
    """Kinematic backend: the body collides as its ``box`` or its inscribed ``disc``."""
    physics: str
    """Dynamic backend: the named numerical settings of the MJX simulation
    (``legnav_jax.envs.physics.PHYSICS``: ``mjx``, ``mjx_fine``)."""
    collision_fall_prob: float
    """Kinematic backend: probability that a step with a collision ends in a fall."""
    randomization: str
    """Dynamic backend: the named environment-factor randomisation drawn at every reset
    (``legnav_jax.envs.mjx_robot.RANDOMIZATIONS``)."""
    measured_model: str
    """Dynamic backend: a user's MJCF of the robot instead of the project's ("": none)."""
    model_mapping: str
    """Dynamic backend: the mapping file of ``measured_model`` ("": inferred)."""
    self_collisions: bool
    """Dynamic backend: False keeps the robot's parts from colliding with each other."""
