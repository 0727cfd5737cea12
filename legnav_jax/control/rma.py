"""The RMA walking policy (Kumar et al. 2021, as *Coupling Vision and Proprioception*
uses it, seed 001 section 1) as a low-level controller, and its networks.

Networks (flax linen; shapes of the seed):

- :class:`BasePolicy`: MLP with 3 hidden layers of 128 on (x_t [30], a_{t-1} [12], the
  velocity command [2], z_t [8]) -> 12 joint-target actions in [-1, 1] (tanh). Without
  extrinsics (the robust baseline) its input has no z_t.
- :class:`EnvEncoder`: MLP 17 -> 256 -> 128 -> 8, e_t -> z_t (trained with the base
  policy by PPO).
- :class:`AdaptationModule`: a 2-layer MLP embeds each (x, a) pair of the last 50 steps
  into 32; three 1-D convolutions over time ([32, 32, 8, 4], [32, 32, 5, 1],
  [32, 32, 5, 1]: 50 -> 11 -> 7 -> 3 steps), flattened and projected to z-hat_t [8].

The controller (:class:`Rma`, registered as ``rma``) tracks (vx, wz) commands: every
0.01 s it appends (x_t, a_{t-1}) to its 50-step history, re-estimates z-hat with the
adaptation module every ``adaptation_every`` ticks (RMA runs it at 10 Hz), and commands
joint PD on the base policy's targets, at the physics step it learnt at (0.005 s). Its
weights come from ``python -m legnav_jax.rma train`` (a file this module reads; it never
imports the learner). The walking policy has no lateral command: ``vy`` is ignored,
``vx`` is clipped to [0, its training maximum] and ``wz`` to its training range.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization, struct

from legnav_jax import robot_model, robots
from legnav_jax.control import kinematics
from legnav_jax.control.base import JointCommand

HISTORY = 50
"""Steps of (x, a) history the adaptation module reads."""
EXTRINSICS = 8
"""Size of z_t."""
STATE_SIZE = 30
"""x_t: 12 joint positions, 12 joint velocities, roll, pitch, 4 foot contacts."""
PAIR_SIZE = STATE_SIZE + robot_model.NUM_JOINTS
"""One history entry: (x_t, a_{t-1})."""
ADAPTATION_CONVS = ((32, 8, 4), (32, 5, 1), (32, 5, 1))
"""(channels, kernel, stride) of the adaptation module's convolutions (the seed's)."""
WEIGHTS_ENV = "LEGNAV_RMA_WEIGHTS"
"""Environment variable naming a weights file (or a folder of ``<robot>.msgpack``)."""


class MLP(nn.Module):
    """Dense ELU layers of ``hidden`` sizes, then a linear layer of ``out`` outputs."""

    hidden: tuple[int, ...]
    out: int
    out_init: Any = nn.initializers.lecun_normal()

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.elu(nn.Dense(width)(x))
        return nn.Dense(self.out, kernel_init=self.out_init)(x)


class BasePolicy(nn.Module):
    """(x [..., 30], a_prev [..., 12], command [..., 2], z [..., 8] or None) -> mean
    action [..., 12] in [-1, 1]."""

    hidden: tuple[int, ...] = (128, 128, 128)
    action_size: int = robot_model.NUM_JOINTS

    @nn.compact
    def __call__(self, state, prev_action, command, z=None):
        parts = [state, prev_action, command] + ([] if z is None else [z])
        x = jnp.concatenate(parts, axis=-1)
        return jnp.tanh(MLP(self.hidden, self.action_size, nn.initializers.orthogonal(0.01))(x))


class EnvEncoder(nn.Module):
    """e_t [..., 17] -> z_t [..., 8] (MLP 256, 128)."""

    hidden: tuple[int, ...] = (256, 128)

    @nn.compact
    def __call__(self, factors: jax.Array) -> jax.Array:
        return MLP(self.hidden, EXTRINSICS)(factors)


class AdaptationModule(nn.Module):
    """History [..., 50, 42] of (x, a) pairs, newest first -> z-hat [..., 8]."""

    embed: tuple[int, ...] = (32, 32)

    @nn.compact
    def __call__(self, history: jax.Array) -> jax.Array:
        lead = history.shape[:-2]
        x = history.reshape((-1,) + history.shape[-2:])
        for i, width in enumerate(self.embed):
            x = nn.Dense(width)(x)
            if i < len(self.embed) - 1:
                x = nn.elu(x)
        for channels, kernel, stride in ADAPTATION_CONVS:
            x = nn.elu(nn.Conv(channels, (kernel,), strides=(stride,), padding="VALID")(x))
        z = nn.Dense(EXTRINSICS)(x.reshape(x.shape[0], -1))
        return z.reshape(lead + (EXTRINSICS,))


def proprioception(qpos: jax.Array, qvel: jax.Array, foot_contacts: jax.Array) -> jax.Array:
    """[30] x_t: joint positions (rad), joint velocities (rad/s), roll and pitch (rad),
    foot contacts (0/1, FR FL RR RL)."""
    frame = kinematics.heading_frame(qpos, qvel)
    return jnp.concatenate(
        [
            qpos[robot_model.JOINT_QPOS],
            qvel[robot_model.JOINT_QVEL],
            jnp.stack([frame.roll, frame.pitch]),
            jnp.asarray(foot_contacts, jnp.float32),
        ]
    ).astype(jnp.float32)


def push_history(history: jax.Array, pair: jax.Array) -> jax.Array:
    """[..., 50, 42] history with ``pair`` [..., 42] as its newest entry, at index 0.

    Newest first: the seed's first convolution (kernel 8, stride 4, no padding) covers
    48 of the 50 steps, so the two it leaves out are the oldest, not the newest.
    """
    return jnp.concatenate([pair[..., None, :], history[..., :-1, :]], axis=-2)


def standardize(x: jax.Array, mean: jax.Array, var: jax.Array, clip: float) -> jax.Array:
    """(x - mean) / sqrt(var + 1e-8), clipped to +-clip (the learner's normaliser)."""
    return jnp.clip((x - mean) * jax.lax.rsqrt(var + 1e-8), -clip, clip)


@struct.dataclass
class Normalizer:
    """Running statistics the policy was trained with, per input field ([D] each).

    Attributes:
      mean: field name -> mean.
      var: field name -> variance.
      clip: normalised values are clipped to +-clip (static).
    """

    mean: dict[str, jax.Array]
    var: dict[str, jax.Array]
    clip: float = struct.field(pytree_node=False, default=5.0)

    def __call__(self, name: str, x: jax.Array) -> jax.Array:
        if name not in self.mean:
            return x
        return standardize(x, self.mean[name], self.var[name], self.clip)


@struct.dataclass
class RmaParams:
    """The controller's numbers (a pytree).

    Attributes:
      policy: the base policy's flax params.
      adaptation: the adaptation module's flax params (an empty dict without extrinsics).
      normalizer: observation statistics of the base policy's inputs.
      kp: [12] joint stiffness, Nm/rad.
      kd: [12] joint damping, Nm s/rad.
      action_scale: [] joint target per unit action, rad.
      standing: [12] the action's zero, rad.
      command_low: [2] lowest (vx, wz) of training.
      command_high: [2] highest (vx, wz) of training.
    """

    policy: Any
    adaptation: Any
    normalizer: Normalizer
    kp: jax.Array
    kd: jax.Array
    action_scale: jax.Array
    standing: jax.Array
    command_low: jax.Array
    command_high: jax.Array


@struct.dataclass
class RmaState:
    """Controller state.

    Attributes:
      history: [50, 42] normalised (x, a_prev) pairs, newest first (zeros at start).
      prev_action: [12] the last action.
      z: [8] the current extrinsics estimate.
      ticks: [] int32 ticks since ``init``.
    """

    history: jax.Array
    prev_action: jax.Array
    z: jax.Array
    ticks: jax.Array


def export(path: str | Path, weights: dict[str, Any]) -> Path:
    """Writes a weights file (msgpack of a dict of arrays and numbers) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    plain = jax.tree_util.tree_map(
        lambda x: x if isinstance(x, str | bool | int | float) else np.asarray(x), weights
    )
    tmp.write_bytes(serialization.msgpack_serialize(plain))
    tmp.replace(path)
    return path


def weights_path(robot: str) -> Path:
    """Where the controller of ``robot`` reads its weights: ``$LEGNAV_RMA_WEIGHTS`` (a
    file, or a folder of ``<robot>.msgpack``), else ``runs/rma_<robot>/rma_policy.msgpack``
    (what ``python -m legnav_jax.rma train`` writes)."""
    given = os.environ.get(WEIGHTS_ENV)
    if given:
        p = Path(given)
        return p / f"{robot}.msgpack" if p.is_dir() else p
    return Path("runs") / f"rma_{robot}" / "rma_policy.msgpack"


def read_weights(path: str | Path) -> dict[str, Any]:
    """The weights dict of a file :func:`export` wrote.

    Raises:
      ValueError: the file is missing or not a weights file.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(
            f"no RMA weights at {path}: train them with `make rma ROBOT=...` "
            f"(python -m legnav_jax.rma train) or point {WEIGHTS_ENV} at a weights file"
        )
    try:
        weights = serialization.msgpack_restore(path.read_bytes())
    except Exception as e:  # msgpack raises several types for a damaged file
        raise ValueError(f"{path} is not an RMA weights file: {e}") from e
    missing = {"policy", "adaptation", "normalizer", "robot"} - set(weights)
    if missing:
        raise ValueError(f"{path} is not an RMA weights file: no {sorted(missing)}")
    return weights


@dataclasses.dataclass(frozen=True)
class Rma:
    """The RMA controller of one robot; build it with :func:`make`.

    Attributes:
      robot: robot name.
      weights: path of the weights file.
      foot_sensors: [4] ``sensordata`` addresses of the feet's floor contacts.
      control_dt: seconds between two ``act`` calls (the policy step), s.
      physics_dt: the physics step the policy was trained at, s.
      adaptation_every: ticks between two adaptation-module updates of z-hat.
      extrinsics: the policy reads z (RMA); False: the robust baseline, which has none.
      policy_hidden: the base policy's hidden layers.
    """

    robot: str
    weights: str
    foot_sensors: tuple[int, ...]
    extrinsics: bool = True
    policy_hidden: tuple[int, ...] = (128, 128, 128)
    control_dt: float = 0.01
    physics_dt: float = 0.005
    adaptation_every: int = 10

    def default_params(self) -> RmaParams:
        """The trained weights, the robot's PD gains and the command ranges of training."""
        w = read_weights(self.weights)
        if w["robot"] != self.robot:
            raise ValueError(
                f"{self.weights} holds the walking policy of {w['robot']!r}, not {self.robot!r}"
            )
        norm = w["normalizer"]
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        return RmaParams(
            policy=w["policy"],
            adaptation=w["adaptation"],
            normalizer=Normalizer(
                mean={k: f32(v) for k, v in norm["mean"].items()},
                var={k: f32(v) for k, v in norm["var"].items()},
                clip=float(norm["clip"]),
            ),
            kp=f32(w["kp"]),
            kd=f32(w["kd"]),
            action_scale=f32(w["action_scale"]),
            standing=f32(w["standing"]),
            command_low=f32(w["command_low"]),
            command_high=f32(w["command_high"]),
        )

    def init(self, params: RmaParams) -> RmaState:
        del params
        return RmaState(
            history=jnp.zeros((HISTORY, PAIR_SIZE), jnp.float32),
            prev_action=jnp.zeros(robot_model.NUM_JOINTS, jnp.float32),
            z=jnp.zeros(EXTRINSICS, jnp.float32),
            ticks=jnp.zeros((), jnp.int32),
        )

    def act(
        self, params: RmaParams, cstate: RmaState, data, v_cmd: jax.Array
    ) -> tuple[RmaState, JointCommand]:
        """Joint PD on the policy's targets for body velocity ``v_cmd`` ([3] vx, vy m/s;
        wz rad/s; vy ignored)."""
        contacts = data.sensordata[jnp.asarray(self.foot_sensors)] > 0
        state = proprioception(data.qpos, data.qvel, contacts)
        norm = params.normalizer
        x, a = norm("state", state), norm("prev_action", cstate.prev_action)
        history = push_history(cstate.history, jnp.concatenate([x, a]))
        command = jnp.clip(jnp.stack([v_cmd[0], v_cmd[2]]), params.command_low, params.command_high)
        z = cstate.z
        if self.extrinsics:
            refresh = cstate.ticks % self.adaptation_every == 0
            z = jnp.where(refresh, AdaptationModule().apply(params.adaptation, history), z)
        policy_z = z if self.extrinsics else None
        base = BasePolicy(self.policy_hidden)
        action = base.apply(params.policy, x, a, norm("command", command), policy_z)
        q_des = params.standing + params.action_scale * action
        zeros = jnp.zeros(robot_model.NUM_JOINTS, jnp.float32)
        joint = JointCommand(q_des=q_des, qd_des=zeros, kp=params.kp, kd=params.kd, tau_ff=zeros)
        next_state = RmaState(history=history, prev_action=action, z=z, ticks=cstate.ticks + 1)
        return next_state, joint


def make(robot: str, weights: str | Path | None = None) -> Rma:
    """The RMA controller of robot ``robot`` (registry factory); the weights file is
    :func:`weights_path` unless given.

    Raises:
      ValueError: an unknown robot, or no weights file (the message says how to train
        one).
    """
    robots.load(robot)  # a clear error for an unknown robot
    path = Path(weights or weights_path(robot))
    w = read_weights(path)
    return Rma(
        robot=robot,
        weights=str(path),
        foot_sensors=robot_model.sensed_foot_addresses(robot),
        extrinsics=bool(w.get("extrinsics", True)),
        policy_hidden=tuple(int(h) for h in np.asarray(w["policy_hidden"]).reshape(-1)),
    )
