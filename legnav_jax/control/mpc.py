"""Convex MPC low-level controller (Di Carlo et al. 2018), jittable and vmappable.

Each ``act`` (every ``control_dt``, 0.02 s by default):
  1. the single-rigid-body state (attitude, CoM position, world angular and linear
     velocity) is read from ``mjx.Data`` and the feet are placed by forward kinematics;
  2. the trot clock of the Raibert controller gives the contact schedule over the MPC
     horizon, and the reference trajectory integrates the velocity command from a
     reference pose (x, y, yaw) that the controller holds and advances by the command
     every tick, kept within a leash of the measured pose: drift from it is corrected
     (re-basing it on the measured pose every tick would never undo drift), and a push
     cannot wind it up;
  3. the condensed QP of :mod:`legnav_jax.control.srb` is solved by the fixed-iteration
     ADMM of :mod:`legnav_jax.control.qp`, warm-started from the previous solution shifted
     by one step, with the smaller iteration budget that warm starts allow
     (:data:`WARM_SOLVER`);
  4. stance legs get the first step's ground reaction forces as torques
     tau = qfrc_bias - J^T f (``kp = 0``, a little joint damping; the bias term holds the
     legs' own weight); swing legs keep the Raibert controller's foot placement, IK and
     joint PD.

Touchdown: a leg whose stance phase has begun is not yet a stance leg until its foot
has touched the floor (its contact sensor) in that phase; until then it keeps the Raibert
controller's joint PD, which takes the foot down to the floor, and the QP's first step
plans no force for it. With the schedule alone, a late foot got its share of the weight
as torques with ``kp = 0`` and nothing to push against: on a leg of little joint inertia
(Menagerie's Spot has no armature: its knee's is 0.015 kg m^2, the project's model's
0.083) the foot was flung at the floor, and the next stance forces launched the trunk
(0.5 m/s for 8 s on this CPU: trunk height 0.40-0.99 m and yaw rates up to 18 rad/s
before, 0.44-0.47 m and 0.42 rad/s with touchdown; ``Mpc.foot_sensors``).

Degrading gracefully: the applied forces are always clipped to the friction pyramid and
the normal-force bounds of the stance feet; if the solver's iterates were non-finite the
weight is shared equally among the stance feet instead; non-finite torques (from a
non-finite state) become zeros. ``MpcState`` flags each case.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from legnav_jax import robot_model, robots
from legnav_jax.control import kinematics, raibert, srb
from legnav_jax.control import qp as qp_lib
from legnav_jax.control.base import JointCommand


@struct.dataclass
class MpcParams:
    """Per-robot numbers of the MPC controller (a pytree, so they can be randomised).

    Attributes:
      body: mass properties of the single rigid body (whole robot about its CoM).
      body_height: [] reference height of the CoM over the floor, m (the standing pose's
        CoM, which the legs pull below the trunk: 5 cm on Spot).
      leash: [2] how far the held reference pose may be from the measured one, (m, rad).
      stance_kd: [12] joint damping on stance legs, Nm s/rad (their kp is 0).
      swing: the Raibert controller's params (gait clock, swing placement, swing PD).
    """

    body: srb.Body
    body_height: jax.Array
    leash: jax.Array
    stance_kd: jax.Array
    swing: raibert.RaibertParams


@struct.dataclass
class MpcState:
    """Controller state.

    Attributes:
      swing: the Raibert controller's state (the gait clock).
      warm: the last QP solution, the next solve's warm start (shifted by one step).
      forces: [4, 3] ground reaction forces applied at the last tick, world frame, N.
      converged: [] the last QP met the solver's tolerances.
      solver_ok: [] the last QP's iterates stayed finite (else the equal split was used).
      torque_ok: [] the last torques were finite (else they were zeroed).
      reference: [3] reference CoM (x, y) and yaw for the next tick (m, m, rad).
      anchored: [] ``reference`` is set (false until the first tick, which takes the
        measured pose).
      touched: [4] bool, the foot has touched the floor since its leg's current stance
        phase began (false through swing): the leg is a stance leg.
    """

    swing: raibert.RaibertState
    warm: qp_lib.WarmStart
    forces: jax.Array
    converged: jax.Array
    solver_ok: jax.Array
    torque_ok: jax.Array
    reference: jax.Array
    anchored: jax.Array
    touched: jax.Array


def srb_config(name: str) -> srb.SrbConfig:
    """The robot's ``[mpc]`` table of ``params.toml`` as an SrbConfig."""
    table = robots.load_section(name, "mpc")
    keys = ("horizon", "dt", "weights", "force_weight", "mu", "fz_min", "fz_max")
    missing = [k for k in keys if k not in table]
    if missing:
        raise ValueError(f"robots/{name}/params.toml [mpc] is missing {', '.join(missing)}")
    return srb.SrbConfig(
        horizon=int(table["horizon"]),
        dt=float(table["dt"]),
        weights=tuple(float(w) for w in table["weights"]),
        force_weight=float(table["force_weight"]),
        mu=float(table["mu"]),
        fz_min=float(table["fz_min"]),
        fz_max=float(table["fz_max"]),
        gravity=raibert.GRAVITY,
    )


def composite_body(
    mj_model: mujoco.MjModel, qpos: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass, CoM and rotational inertia about the CoM of the whole robot at ``qpos``.

    Args:
      mj_model: the C MuJoCo model.
      qpos: [nq] pose, trunk level (the inertia is expressed in the world frame there, which
        is then the trunk frame).

    Returns:
      (mass kg, [3] CoM in the world m, [3, 3] inertia kg m^2).
    """
    data = mujoco.MjData(mj_model)
    data.qpos[:] = qpos
    mujoco.mj_forward(mj_model, data)
    mass = mj_model.body_mass[1:]
    com = (mass[:, None] * data.xipos[1:]).sum(0) / mass.sum()
    inertia = np.zeros((3, 3))
    for b in range(1, mj_model.nbody):
        rot = data.ximat[b].reshape(3, 3)
        r = data.xipos[b] - com
        inertia += rot @ np.diag(mj_model.body_inertia[b]) @ rot.T
        inertia += mj_model.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return float(mass.sum()), com, inertia


def contact_schedule(
    params: raibert.RaibertParams, time: jax.Array, v_cmd: jax.Array, dt: float, horizon: int
) -> jax.Array:
    """[N, 4] stance flags of the Raibert trot clock at time + k dt, k = 0 .. N-1.

    The same rule as :class:`legnav_jax.control.raibert.Raibert`: a leg is in stance for
    the first ``duty_factor`` of its period, and every leg is under a (near) zero command.
    """
    period = params.stance_duration / params.duty_factor
    t = time + dt * jnp.arange(horizon, dtype=jnp.float32)
    phase = jnp.mod(t[:, None] / period + jnp.asarray(raibert.TROT_OFFSETS), 1.0)
    walking = jnp.any(jnp.abs(v_cmd) > raibert.STAND_COMMAND)
    return (phase < params.duty_factor) | ~walking


def clip_forces(
    config: srb.SrbConfig, forces: jax.Array, stance: jax.Array, mg: jax.Array
) -> jax.Array:
    """Forces [4, 3] (N, world) moved into the stance feet's bounds and friction pyramid."""
    fz = jnp.clip(forces[:, 2], config.fz_min * mg, config.fz_max * mg) * stance
    limit = (config.mu * fz)[:, None]
    return jnp.concatenate([jnp.clip(forces[:, :2], -limit, limit), fz[:, None]], axis=-1)


def advance_reference(pose: jax.Array, v_cmd: jax.Array, dt: float) -> jax.Array:
    """[3] (x, y, yaw) moved for ``dt`` s at body-frame command ``v_cmd`` (m/s, rad/s)."""
    c, s = jnp.cos(pose[2]), jnp.sin(pose[2])
    step = jnp.stack([c * v_cmd[0] - s * v_cmd[1], s * v_cmd[0] + c * v_cmd[1], v_cmd[2]])
    return pose + dt * step


def _shift(x: jax.Array, block: int) -> jax.Array:
    """Drops the first ``block`` entries and repeats the last block (the next horizon)."""
    return jnp.concatenate([x[block:], x[-block:]])


@dataclasses.dataclass(frozen=True)
class Mpc:
    """Convex MPC controller of one robot (static part; numbers in MpcParams).

    Attributes:
      robot: robot name, e.g. ``"a1"``.
      leg: the leg dimensions (from the MJCF model).
      problem: the MPC problem (horizon, weights, friction, force bounds).
      solver: the ADMM settings (default :data:`WARM_SOLVER`).
      trunk_id: body id of the trunk (its subtree CoM is the robot's CoM).
      control_dt: seconds between two ``act`` calls (one QP solve each), s.
      foot_sensors: [4] ``sensordata`` addresses of the feet's floor contacts (FR, FL, RR,
        RL; :func:`legnav_jax.robot_model.foot_sensor_addresses`): a leg becomes a stance
        leg at its foot's touchdown (module docstring). None: at the scheduled time.
    """

    robot: str
    leg: robot_model.LegGeometry
    problem: srb.SrbConfig
    solver: qp_lib.ADMMConfig
    trunk_id: int
    control_dt: float = 0.02
    foot_sensors: tuple[int, ...] | None = None

    @property
    def swing_controller(self) -> raibert.Raibert:
        """The Raibert controller that drives the swing legs, ticking at our rate."""
        return raibert.Raibert(robot=self.robot, leg=self.leg, control_dt=self.control_dt)

    def default_params(self) -> MpcParams:
        """The robot's numbers: mass properties from the project's MJCF model, ``[mpc]``
        gains."""
        mj_model = robot_model.load_mj_model(self.robot)
        pose = robot_model.standing_pose(self.robot)
        qpos = np.zeros(mj_model.nq)
        qpos[robot_model.ROOT_POS] = (0.0, 0.0, pose.height)
        qpos[robot_model.ROOT_QUAT] = (1.0, 0.0, 0.0, 0.0)
        qpos[robot_model.JOINT_QPOS] = pose.joint_vector()
        return self.params_for_model(mj_model, qpos)

    def params_for_model(self, mj_model: mujoco.MjModel, qpos: np.ndarray) -> MpcParams:
        """The numbers for the robot that ``mj_model`` describes, standing at ``qpos``
        ([nq], trunk level): its own mass, CoM height and inertia, and the ``[mpc]`` gains
        of the robot this controller was made for. The dynamic backend asks for these when
        it simulates a user's model (``--measured-model``), as a lab plans with its own
        robot's mass properties; Menagerie's Spot weighs 50.3 kg where the project's
        model weighs 32.5, and MPC planned with the latter falls within 2 s."""
        table = robots.load_section(self.robot, "mpc")
        mass, com, inertia = composite_body(mj_model, qpos)
        kd = [float(v) for v in table["stance_kd"]]
        if len(kd) != robot_model.JOINTS_PER_LEG:
            raise ValueError(
                f"robots/{self.robot}/params.toml [mpc] stance_kd needs "
                f"{robot_model.JOINTS_PER_LEG} values (abduction, hip, knee)"
            )
        leash = [float(v) for v in table["leash"]]
        if len(leash) != 2:
            raise ValueError(f"robots/{self.robot}/params.toml [mpc] leash needs (m, rad)")
        return MpcParams(
            body=srb.Body(mass=jnp.float32(mass), inertia=jnp.asarray(inertia, jnp.float32)),
            body_height=jnp.float32(com[2]),
            leash=jnp.asarray(leash, jnp.float32),
            stance_kd=jnp.tile(jnp.asarray(kd, jnp.float32), robot_model.NUM_LEGS),
            swing=self.swing_controller.default_params(),
        )

    def init(self, params: MpcParams) -> MpcState:
        n, m = self.problem.num_variables, self.problem.num_constraints
        contacts = contact_schedule(
            params.swing, jnp.zeros(()), jnp.zeros(3), self.problem.dt, self.problem.horizon
        )
        # Start from the weight shared by the stance feet at every step.
        share = contacts / jnp.maximum(contacts.sum(-1, keepdims=True), 1)
        x = jnp.zeros((self.problem.horizon, srb.NUM_FEET, 3)).at[..., 2].set(share)
        false = jnp.zeros((), bool)
        return MpcState(
            swing=self.swing_controller.init(params.swing),
            warm=qp_lib.WarmStart(x=x.reshape(n), z=jnp.zeros(m), y=jnp.zeros(m)),
            forces=jnp.zeros((srb.NUM_FEET, 3), jnp.float32),
            converged=false,
            solver_ok=~false,
            torque_ok=~false,
            reference=jnp.zeros(3, jnp.float32),
            anchored=false,
            touched=jnp.zeros(srb.NUM_FEET, bool),
        )

    def srb_state(self, data) -> tuple[jax.Array, jax.Array, jax.Array]:
        """SRB state [13], feet relative to the CoM [4, 3] (world, m) and the trunk rotation."""
        qpos, qvel = data.qpos, data.qvel
        rot = kinematics.quat_to_matrix(qpos[robot_model.ROOT_QUAT])
        frame = kinematics.heading_frame(qpos, qvel)
        trunk = qpos[robot_model.ROOT_POS]
        com = data.subtree_com[self.trunk_id]
        omega = rot @ qvel[robot_model.ROOT_ANGVEL]
        vel = qvel[robot_model.ROOT_LINVEL] + jnp.cross(omega, com - trunk)
        rpy = jnp.stack([frame.roll, frame.pitch, frame.yaw])
        x0 = srb.make_state(rpy, com, omega, vel, self.problem.gravity)
        q = qpos[robot_model.JOINT_QPOS].reshape(robot_model.NUM_LEGS, -1)
        sides = jnp.asarray(robot_model.LEG_SIDE)
        feet_body = jnp.asarray(self.leg.hip_positions()) + kinematics.legs_fk(q, sides, self.leg)
        feet = trunk + feet_body @ rot.T - com
        return x0, feet, rot

    def leashed_reference(self, params: MpcParams, cstate: MpcState, x0: jax.Array) -> jax.Array:
        """[3] reference (x, y, yaw) of this tick: the held one, pulled within the leash.

        The yaw is expressed next to the measured yaw (no 2 pi jumps in the QP).
        """
        measured = jnp.stack([x0[srb.POS.start], x0[srb.POS.start + 1], x0[srb.YAW]])
        held = jnp.where(cstate.anchored, cstate.reference, measured)
        dxy = held[:2] - measured[:2]
        dist = jnp.linalg.norm(dxy)
        dxy = dxy * jnp.minimum(1.0, params.leash[0] / jnp.maximum(dist, 1e-9))
        dyaw = jnp.arctan2(jnp.sin(held[2] - measured[2]), jnp.cos(held[2] - measured[2]))
        dyaw = jnp.clip(dyaw, -params.leash[1], params.leash[1])
        start = measured + jnp.concatenate([dxy, dyaw[None]])
        # A non-finite state must not poison the held reference.
        return jnp.where(jnp.all(jnp.isfinite(start)), start, jnp.nan_to_num(held))

    def act(
        self, params: MpcParams, cstate: MpcState, data, v_cmd: jax.Array
    ) -> tuple[MpcState, JointCommand]:
        """Joint command for body velocity ``v_cmd`` ([3] vx, vy m/s; wz rad/s)."""
        cfg = self.problem
        contacts = contact_schedule(params.swing, cstate.swing.time, v_cmd, cfg.dt, cfg.horizon)
        touched = self.stance_legs(cstate, data, contacts[0])
        contacts = contacts.at[0].set(touched)
        stance = touched.astype(jnp.float32)
        x0, feet, rot = self.srb_state(data)
        start = self.leashed_reference(params, cstate, x0)
        x_ref = srb.reference_trajectory(cfg, x0, v_cmd, params.body_height, start)
        problem = srb.build_qp(cfg, params.body, x0, feet, contacts, x_ref)
        sol = qp_lib.solve(self.solver, problem, cstate.warm)

        mg = srb.force_scale(cfg, params.body)
        planned = sol.x[: srb.FORCE_SIZE].reshape(srb.NUM_FEET, 3) * mg
        share = stance / jnp.maximum(stance.sum(), 1.0)
        equal = jnp.zeros((srb.NUM_FEET, 3)).at[:, 2].set(mg * share)
        forces = clip_forces(cfg, jnp.where(sol.finite, planned, equal), stance, mg)

        swing_state, swing_cmd = self.swing_controller.act(params.swing, cstate.swing, data, v_cmd)
        q = data.qpos[robot_model.JOINT_QPOS].reshape(robot_model.NUM_LEGS, -1)
        jac = kinematics.legs_jacobian(q, jnp.asarray(robot_model.LEG_SIDE), self.leg)
        force_body = forces @ rot  # rows: R^T f
        # Quasi-static whole-body balance of a stance leg: tau = qfrc_bias - J^T f. The bias
        # (gravity and Coriolis of the legs) matters: Spot's legs are half its mass.
        bias = data.qfrc_bias[robot_model.JOINT_QVEL]
        tau = bias - jnp.einsum("lij,li->lj", jac, force_body).reshape(-1)
        torque_ok = jnp.all(jnp.isfinite(tau))
        tau = jnp.where(torque_ok, tau, 0.0)

        on_ground = jnp.repeat(stance, robot_model.JOINTS_PER_LEG) > 0.5
        command = JointCommand(
            q_des=swing_cmd.q_des,
            qd_des=swing_cmd.qd_des,
            kp=jnp.where(on_ground, 0.0, swing_cmd.kp),
            kd=jnp.where(on_ground, params.stance_kd, swing_cmd.kd),
            tau_ff=jnp.where(on_ground, tau, 0.0),
        )
        rows = srb.NUM_FEET * srb.ROWS_PER_FOOT
        warm = qp_lib.WarmStart(
            x=_shift(sol.x, srb.FORCE_SIZE), z=_shift(sol.z, rows), y=_shift(sol.y, rows)
        )
        state = MpcState(
            swing=swing_state,
            warm=warm,
            forces=forces,
            converged=sol.converged,
            solver_ok=sol.finite,
            torque_ok=torque_ok,
            reference=advance_reference(start, v_cmd, self.control_dt),
            anchored=jnp.ones((), bool),
            touched=touched,
        )
        return state, command

    def stance_legs(self, cstate: MpcState, data, scheduled: jax.Array) -> jax.Array:
        """[4] bool stance legs of this tick: ``scheduled`` ([4] bool, the trot clock's)
        whose foot touches the floor now or did since the stance phase began (so a foot
        that bounces stays in stance); all of ``scheduled`` without ``foot_sensors``."""
        if self.foot_sensors is None:
            return scheduled
        touching = data.sensordata[jnp.asarray(self.foot_sensors)] > 0
        return scheduled & (cstate.touched | touching)


WARM_SOLVER = qp_lib.ADMMConfig(iterations=60, rho_updates=2)
"""The controller's ADMM budget, half the cold-start default of :class:`qp_lib.ADMMConfig`.

Every tick starts from the last tick's solution shifted by one MPC step, so few iterations
are left to do. In 20 s closed-loop walks on the CPU (all three robots; standing, three
random commands, a lateral push: 475 ticks sampled each), every sampled tick converged at
60 iterations with 2 rho updates, as at 120 with 3; at 40 with 1, 99.8% did (A1, Spot)
and every controller bar was still met.
"""


def make(robot: str, solver: qp_lib.ADMMConfig | None = None, control_dt: float = 0.02) -> Mpc:
    """The MPC controller of robot ``robot`` (registry factory)."""
    mj_model = robot_model.load_mj_model(robot)
    trunk_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, robot_model.TRUNK_BODY)
    if trunk_id < 0:
        raise ValueError(f"robots/{robot}/robot.xml has no body named {robot_model.TRUNK_BODY!r}")
    return Mpc(
        robot=robot,
        leg=robot_model.leg_geometry(mj_model),
        problem=srb_config(robot),
        solver=solver or WARM_SOLVER,
        trunk_id=int(trunk_id),
        control_dt=control_dt,
        foot_sensors=robot_model.sensed_foot_addresses(robot),
    )
