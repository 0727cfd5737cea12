"""A jittable Raibert trot controller: gait clock, foot placement, leg IK, joint PD.

Each control tick:
  1. the gait clock gives every leg a phase; the trot pairs {FR, RL} and {FL, RR} are half
     a period apart and a leg is in stance for the first ``duty_factor`` of its period
     (under a zero command every leg stays in stance and the robot stands);
  2. foot targets are set in the trunk frame: a stance foot moves backwards from where it
     touched down at the commanded hip velocity (commanded body velocity plus the
     yaw-rate motion of the hip) at the commanded height; a swing foot travels from where
     it lifted off to the Raibert
     landing point ``p = p_hip + v T_stance / 2 + k (v - v_des)`` (x and y; v the
     measured hip velocity in the heading frame) on a raised-cosine profile with
     ``swing_height`` clearance. Stance feet all at one height under the trunk make the
     legs hold it level and at height;
  3. closed-form IK turns the targets into joint angles;
  4. the command is joint PD on the IK angles plus a feed-forward that carries the
     robot's weight on the stance legs (tau = J^T f).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax import robot_model, robots
from legnav_jax.control import kinematics
from legnav_jax.control.base import JointCommand
from legnav_jax.control.kinematics import heading_frame

GRAVITY = 9.81  # m/s^2

STAND_COMMAND = 1e-3
"""Commands with every |component| below this (m/s, rad/s) make the robot stand, not trot."""

TROT_OFFSETS = (0.0, 0.5, 0.5, 0.0)
"""Gait-phase offset per leg (FR, FL, RR, RL): FR and RL together, FL and RR opposite."""


@struct.dataclass
class RaibertParams:
    """Per-robot numbers of the controller (a pytree, so they can be randomised).

    Attributes:
      kp: [12] joint stiffness, Nm/rad.
      kd: [12] joint damping, Nm s/rad.
      stance_duration: [] seconds a foot stays on the ground per stride, s.
      duty_factor: [] fraction of the stride in stance.
      swing_height: [] apex of the swing foot over its stance height, m.
      placement_gain: [] k of the Raibert placement, s.
      body_height: [] commanded trunk height over the floor, m (default: the standing
        pose's, by forward kinematics).
      mass: [] total robot mass the stance legs carry, kg.
    """

    kp: jax.Array
    kd: jax.Array
    stance_duration: jax.Array
    duty_factor: jax.Array
    swing_height: jax.Array
    placement_gain: jax.Array
    body_height: jax.Array
    mass: jax.Array


@struct.dataclass
class RaibertState:
    """Controller state: the gait clock and where each foot's current phase began.

    Attributes:
      time: [] gait-clock time, s (runs from ``init``; held while standing, see ``act``).
      anchor: [4, 2] trunk-frame (x, y) of each foot when its current stance or swing
        began (measured by forward kinematics), m.
      anchor_time: [4] time at which that phase began, s.
      in_stance: [4] bool, the leg was in stance at the previous tick.
      stand_time: [] seconds the robot has been standing under a zero command, s.
    """

    time: jax.Array
    anchor: jax.Array
    anchor_time: jax.Array
    in_stance: jax.Array
    stand_time: jax.Array


def _leg_gains(values: list[float], name: str, key: str) -> jax.Array:
    if len(values) != robot_model.JOINTS_PER_LEG:
        raise ValueError(
            f"robots/{name}/params.toml [raibert] {key} needs {robot_model.JOINTS_PER_LEG} "
            f"values (abduction, hip, knee), got {len(values)}"
        )
    return jnp.tile(jnp.asarray(values, jnp.float32), robot_model.NUM_LEGS)


@dataclasses.dataclass(frozen=True)
class Raibert:
    """Raibert trot controller of one robot (static part; numbers in RaibertParams).

    Attributes:
      robot: robot name, e.g. ``"spot"``.
      leg: the leg dimensions (from the MJCF model).
      control_dt: seconds between two ``act`` calls, s (250 Hz, near the paper's 240 Hz).
    """

    robot: str
    leg: robot_model.LegGeometry
    control_dt: float = 0.004

    def default_params(self) -> RaibertParams:
        """The robot's ``[raibert]`` table of ``params.toml`` as a RaibertParams."""
        table = robots.load_section(self.robot, "raibert")
        mj_model = robot_model.load_mj_model(self.robot)
        duty = float(table["duty_factor"])
        if not 0.5 <= duty < 1.0:
            raise ValueError(
                f"robots/{self.robot}/params.toml [raibert] duty_factor={duty}: a trot needs "
                "0.5 <= duty_factor < 1 so that one pair is always on the ground"
            )
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        return RaibertParams(
            kp=_leg_gains(table["kp"], self.robot, "kp"),
            kd=_leg_gains(table["kd"], self.robot, "kd"),
            stance_duration=f32(table["stance_duration"]),
            duty_factor=f32(duty),
            swing_height=f32(table["swing_height"]),
            placement_gain=f32(table["placement_gain"]),
            body_height=f32(
                kinematics.standing_height(robot_model.standing_pose(self.robot).joints, self.leg)
            ),
            mass=f32(mj_model.body_mass.sum()),
        )

    def nominal_feet(self) -> jax.Array:
        """[4, 3] trunk-frame foot positions under the thighs, z = 0, m."""
        hips = jnp.asarray(self.leg.hip_positions())
        return hips.at[:, 1].add(jnp.asarray(robot_model.LEG_SIDE) * self.leg.abduction_offset)

    def init(self, params: RaibertParams) -> RaibertState:
        del params
        return RaibertState(
            time=jnp.zeros((), jnp.float32),
            anchor=self.nominal_feet()[:, :2],
            anchor_time=jnp.zeros(robot_model.NUM_LEGS, jnp.float32),
            # "Not in stance" makes the first tick anchor the stance feet where they are.
            in_stance=jnp.zeros(robot_model.NUM_LEGS, bool),
            stand_time=jnp.zeros((), jnp.float32),
        )

    def act(
        self, params: RaibertParams, cstate: RaibertState, data, v_cmd: jax.Array
    ) -> tuple[RaibertState, JointCommand]:
        """Joint command for body velocity ``v_cmd`` ([3] vx, vy m/s; wz rad/s)."""
        leg = self.leg
        q = data.qpos[robot_model.JOINT_QPOS].reshape(robot_model.NUM_LEGS, -1)
        frame = heading_frame(data.qpos, data.qvel)
        sides = jnp.asarray(robot_model.LEG_SIDE)
        hips = jnp.asarray(leg.hip_positions())
        nominal = self.nominal_feet()[:, :2]
        foot_z = -(params.body_height - leg.foot_radius)

        def hip_velocity(v_xy, wz):
            return v_xy + wz * jnp.stack([-nominal[:, 1], nominal[:, 0]], -1)

        v_des = hip_velocity(v_cmd[:2], v_cmd[2])  # [4, 2]
        v_now = hip_velocity(frame.velocity[:2], frame.yaw_rate)

        t = cstate.time
        period = params.stance_duration / params.duty_factor
        phase = jnp.mod(t / period + jnp.asarray(TROT_OFFSETS), 1.0)  # [4]
        # Under a (near) zero command every leg stays in stance: the robot stands still.
        walking = jnp.any(jnp.abs(v_cmd) > STAND_COMMAND)
        stance = (phase < params.duty_factor) | ~walking
        swing_s = (phase - params.duty_factor) / (1.0 - params.duty_factor)

        # A phase change re-anchors the foot where it is, so targets never jump; so does the
        # first walking tick after standing (else a stance foot anchored when standing began
        # would sweep back by v_des times the whole standing time at once).
        feet = kinematics.legs_fk(q, sides, leg) + hips
        restart = walking & (cstate.stand_time > 0.0)
        changed = (stance != cstate.in_stance) | restart
        anchor = jnp.where(changed[:, None], feet[:, :2], cstate.anchor)
        anchor_time = jnp.where(changed, t, cstate.anchor_time)

        # Stance: the foot sweeps backwards at the commanded hip velocity.
        stance_xy = anchor - v_des * (t - anchor_time)[:, None]
        # Swing: towards the Raibert landing point on a raised-cosine profile.
        half_stride = 0.5 * params.stance_duration
        land_xy = nominal + v_now * half_stride + params.placement_gain * (v_now - v_des)
        blend = 0.5 * (1.0 - jnp.cos(jnp.pi * swing_s))
        swing_xy = anchor + (land_xy - anchor) * blend[:, None]
        xy = jnp.where(stance[:, None], stance_xy, swing_xy)
        lift = jnp.where(stance, 0.0, params.swing_height * jnp.sin(jnp.pi * swing_s))
        target = jnp.concatenate([xy, (foot_z + lift)[:, None]], -1)  # [4, 3]

        # Trunk-frame targets: stance feet at one height hold the trunk parallel to the floor.
        q_des = kinematics.legs_ik(target - hips, sides, leg)

        n_stance = jnp.maximum(jnp.sum(stance), 1)
        weight_h = jnp.array([0.0, 0.0, -1.0]) * params.mass * GRAVITY / n_stance
        force_body = frame.tilt.T @ weight_h
        jac = kinematics.legs_jacobian(q, sides, leg)  # [4, 3, 3]
        tau = jnp.einsum("lij,i->lj", jac, force_body) * stance[:, None]

        command = JointCommand(
            q_des=q_des.reshape(-1),
            qd_des=jnp.zeros(robot_model.NUM_JOINTS, jnp.float32),
            kp=params.kp,
            kd=params.kd,
            tau_ff=tau.reshape(-1),
        )
        # After a full gait period of standing the clock is held where the {FR, RL} pair is
        # about to lift off, so the gait restarts cleanly from stance; a free-running clock
        # restarts it at a random phase, with a foot snapped to mid-swing (a jolt that tips
        # the robots over). A brief zero crossing of the command keeps the clock running.
        stand_time = jnp.where(walking, 0.0, cstate.stand_time + self.control_dt)
        settled = stand_time >= period
        next_time = jnp.where(settled, params.duty_factor * period, t + self.control_dt)
        next_state = RaibertState(
            time=next_time,
            anchor=anchor,
            anchor_time=anchor_time,
            in_stance=stance,
            stand_time=stand_time,
        )
        return next_state, command


def make(robot: str) -> Raibert:
    """The Raibert controller of robot ``robot`` (registry factory)."""
    return Raibert(robot=robot, leg=robot_model.leg_geometry(robot_model.load_mj_model(robot)))
