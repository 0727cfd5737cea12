"""The interface every low-level controller implements (Raibert, convex MPC, RMA).

A controller turns a body-velocity command into a joint command at its own rate inside
the dynamic backend's navigation step. It is a frozen object of static parameters with
two pure functions, jittable and vmappable:

    controller.init(params) -> cstate
    controller.act(params, cstate, data, v_cmd) -> (cstate, JointCommand)

``params`` is a pytree of per-robot (and possibly randomised) numbers; ``data`` is the
current ``mjx.Data``; ``v_cmd`` is [3] body-frame (vx, vy, wz), m/s, m/s, rad/s.
"""

from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class JointCommand:
    """Per-joint command held over the physics substeps until the next ``act``.

    The backend applies tau = kp (q_des - q) + kd (qd_des - qd) + tau_ff at every physics
    step, clipped to the robot's torque limits. All fields are [12] float32 in the
    robot's joint order (FR, FL, RR, RL) x (abduction, hip, knee); rad, rad/s, Nm/rad,
    Nm s/rad, Nm.
    """

    q_des: jax.Array
    qd_des: jax.Array
    kp: jax.Array
    kd: jax.Array
    tau_ff: jax.Array

    def torque(self, q: jax.Array, qd: jax.Array) -> jax.Array:
        """[12] PD plus feed-forward torque at joint positions q and velocities qd, Nm."""
        return self.kp * (self.q_des - q) + self.kd * (self.qd_des - qd) + self.tau_ff

    @classmethod
    def zeros(cls) -> JointCommand:
        z = jnp.zeros(12, jnp.float32)
        return cls(q_des=z, qd_des=z, kp=z, kd=z, tau_ff=z)


class Controller(Protocol):
    """A jittable low-level controller.

    A controller may also have ``physics_dt`` (s): the physics step it needs (a learned
    walking policy runs at the step it was trained at); the MJX backend then uses it.
    """

    @property
    def control_dt(self) -> float:
        """Seconds between two ``act`` calls (a multiple of the physics step)."""

    def init(self, params: Any) -> Any:
        """Initial controller state (gait clock, warm starts, histories)."""

    def act(
        self, params: Any, cstate: Any, data: Any, v_cmd: jax.Array
    ) -> tuple[Any, JointCommand]:
        """Next joint command for body-velocity command ``v_cmd`` ([3])."""
