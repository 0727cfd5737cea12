"""Single-rigid-body model of a quadruped and the condensed convex-MPC QP built from it.

The model is the convex MPC of the MIT Cheetah 3 (Di Carlo et al., IROS 2018), in the form
of the motion-imitation ``mpc_osqp`` code. The state (13) is::

    x = [roll, pitch, yaw, p_x, p_y, p_z, w_x, w_y, w_z, v_x, v_y, v_z, -g]

(rad, m, rad/s world frame, m/s world frame, m/s^2). The inputs are the ground reaction
forces of the four feet, world frame, in the robot's leg order (FR, FL, RR, RL). With the
attitude linearised about the current yaw (small roll and pitch) the continuous dynamics are
linear::

    d(rpy)/dt = Rz(yaw)^T w
    d(p)/dt   = v
    d(w)/dt   = I_w^-1 sum_i r_i x f_i,   I_w = Rz I_body Rz^T
    d(v)/dt   = sum_i f_i / m + [0, 0, -g]

with r_i the foot position relative to the centre of mass. The augmented matrix
[[A, B], [0, 0]] is nilpotent of order 3, so its zero-order-hold discretisation
exp(M dt) = I + M dt + M^2 dt^2 / 2 is exact. Over a horizon of N steps (feet, yaw and
inertia held at their current values) the states are X = Aqp x0 + Bqp U, and the QP over the
forces U, scaled by m g so the variables are O(1), is::

    min  (X - X_ref)^T L (X - X_ref) / 2 + alpha |U_N|^2 / 2
    s.t. |f_x|, |f_y| <= mu f_z (4 rows per foot), f_z in c [fz_min, fz_max] (1 row)

with c the contact flag of the foot at that step (swing feet are held at zero through their
bounds, so every instance has the same shapes). ``alpha`` acts on forces in Newtons.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from legnav_jax.control import qp as qp_lib

STATE_SIZE = 13
NUM_FEET = 4
FORCE_SIZE = 3 * NUM_FEET
ROWS_PER_FOOT = 5
RPY = slice(0, 3)
POS = slice(3, 6)
OMEGA = slice(6, 9)
VEL = slice(9, 12)
GRAVITY = 12
YAW = 2
HEIGHT = 5


@dataclasses.dataclass(frozen=True)
class SrbConfig:
    """Static settings of the MPC problem (DESIGN.md "Controller facts"; motion-imitation).

    Attributes:
      horizon: number of MPC steps N.
      dt: duration of one MPC step, s.
      weights: 13 state-error weights in state order (rpy, p, omega, v, -g).
      force_weight: regulariser alpha on the squared forces, 1/N^2.
      mu: friction coefficient of the pyramid |f_x|, |f_y| <= mu f_z.
      fz_min: lower bound on a stance foot's normal force, in units of m g.
      fz_max: upper bound on a stance foot's normal force, in units of m g.
      gravity: gravitational acceleration, m/s^2.
    """

    horizon: int = 10
    dt: float = 0.025
    weights: tuple[float, ...] = (5.0, 5.0, 0.2, 0.0, 0.0, 10.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0)
    force_weight: float = 1e-5
    mu: float = 0.5
    fz_min: float = 0.1
    fz_max: float = 10.0
    gravity: float = 9.81

    def __post_init__(self):
        if self.horizon < 1:
            raise ValueError(f"SrbConfig.horizon must be >= 1, got {self.horizon}")
        if self.dt <= 0.0:
            raise ValueError(f"SrbConfig.dt must be positive seconds, got {self.dt}")
        if len(self.weights) != STATE_SIZE or min(self.weights) < 0.0:
            raise ValueError(
                f"SrbConfig.weights needs {STATE_SIZE} non-negative numbers "
                f"(rpy, p, omega, v, -g), got {self.weights}"
            )
        if self.force_weight <= 0.0:
            raise ValueError("SrbConfig.force_weight must be positive (it keeps the QP convex)")
        if self.mu <= 0.0:
            raise ValueError(f"SrbConfig.mu must be positive, got {self.mu}")
        if not 0.0 <= self.fz_min <= self.fz_max:
            raise ValueError(
                f"SrbConfig needs 0 <= fz_min <= fz_max (units of m g), got "
                f"fz_min={self.fz_min}, fz_max={self.fz_max}"
            )

    @property
    def num_variables(self) -> int:
        """QP variables: N x 4 feet x 3 force components."""
        return self.horizon * FORCE_SIZE

    @property
    def num_constraints(self) -> int:
        """QP rows: N x 4 feet x 5 (friction pyramid and normal-force bounds)."""
        return self.horizon * NUM_FEET * ROWS_PER_FOOT


@struct.dataclass
class Body:
    """Mass properties of the single rigid body (a pytree, so it can be randomised).

    Attributes:
      mass: scalar total mass, kg.
      inertia: [3, 3] rotational inertia about the centre of mass, body frame, kg m^2.
    """

    mass: jax.Array
    inertia: jax.Array


def rot_z(yaw: jax.Array) -> jax.Array:
    """[3, 3] rotation about z by ``yaw`` (rad)."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    zero, one = jnp.zeros_like(yaw), jnp.ones_like(yaw)
    return jnp.stack(
        [jnp.stack([c, -s, zero]), jnp.stack([s, c, zero]), jnp.stack([zero, zero, one])]
    )


def skew(v: jax.Array) -> jax.Array:
    """[3, 3] matrix [v]x with [v]x w = v x w."""
    zero = jnp.zeros_like(v[0])
    return jnp.stack(
        [
            jnp.stack([zero, -v[2], v[1]]),
            jnp.stack([v[2], zero, -v[0]]),
            jnp.stack([-v[1], v[0], zero]),
        ]
    )


def make_state(rpy, pos, omega, vel, gravity: float) -> jax.Array:
    """[13] SRB state from attitude [3] rad, position [3] m, world angular velocity [3]
    rad/s and world linear velocity [3] m/s."""
    g = jnp.full((1,), -gravity, jnp.float32)
    return jnp.concatenate([rpy, pos, omega, vel, g]).astype(jnp.float32)


def continuous_dynamics(body: Body, yaw: jax.Array, feet: jax.Array):
    """Yaw-linearised continuous SRB dynamics dx/dt = A x + B f.

    Args:
      body: mass properties.
      yaw: scalar yaw about which the attitude kinematics are linearised, rad.
      feet: [4, 3] foot positions relative to the centre of mass, world frame, m.

    Returns:
      A [13, 13] and B [13, 12] (forces in N, world frame).
    """
    rz = rot_z(yaw)
    a = jnp.zeros((STATE_SIZE, STATE_SIZE), jnp.float32)
    a = a.at[RPY, OMEGA].set(rz.T)
    a = a.at[POS, VEL].set(jnp.eye(3))
    a = a.at[VEL.stop - 1, GRAVITY].set(1.0)
    inv_inertia = jnp.linalg.inv(rz @ body.inertia @ rz.T)
    ang = jnp.stack([inv_inertia @ skew(r) for r in feet])  # [4, 3, 3]
    b = jnp.zeros((STATE_SIZE, NUM_FEET, 3), jnp.float32)
    b = b.at[OMEGA].set(jnp.transpose(ang, (1, 0, 2)))
    b = b.at[VEL].set(jnp.broadcast_to(jnp.eye(3)[:, None, :] / body.mass, (3, NUM_FEET, 3)))
    return a, b.reshape(STATE_SIZE, FORCE_SIZE)


def discretise(a: jax.Array, b: jax.Array, dt: float):
    """Exact zero-order-hold discretisation (the augmented matrix is nilpotent, M^3 = 0).

    Returns:
      Ad [13, 13] and Bd [13, 12] with x_{k+1} = Ad x_k + Bd f_k.
    """
    eye = jnp.eye(STATE_SIZE, dtype=a.dtype)
    ad = eye + a * dt + (a @ a) * (0.5 * dt * dt)
    bd = b * dt + (a @ b) * (0.5 * dt * dt)
    return ad, bd


def condense(ad: jax.Array, bd: jax.Array, horizon: int):
    """Stacks the horizon: X = Aqp x0 + Bqp U with X = [x_1 .. x_N], U = [f_0 .. f_{N-1}].

    Returns:
      Aqp [13 N, 13] and Bqp [13 N, 12 N].
    """

    def power(p, _):
        nxt = ad @ p
        return nxt, p

    _, powers = jax.lax.scan(power, jnp.eye(STATE_SIZE, dtype=ad.dtype), None, length=horizon)
    aqp = (powers @ ad).reshape(horizon * STATE_SIZE, STATE_SIZE)  # Ad^1 .. Ad^N
    blocks = powers @ bd  # [N, 13, 12]: Ad^k Bd
    k, j = np.meshgrid(np.arange(horizon), np.arange(horizon), indexing="ij")
    lag = np.clip(k - j, 0, horizon - 1)
    bqp = jnp.where((k >= j)[:, :, None, None], blocks[lag], 0.0)  # [N, N, 13, 12]
    bqp = jnp.transpose(bqp, (0, 2, 1, 3)).reshape(horizon * STATE_SIZE, horizon * FORCE_SIZE)
    return aqp, bqp


def reference_trajectory(
    config: SrbConfig,
    x0: jax.Array,
    v_cmd: jax.Array,
    height: jax.Array,
    start: jax.Array | None = None,
) -> jax.Array:
    """Desired states over the horizon from a body-frame velocity command.

    Roll and pitch are levelled, the height is held at ``height``, the yaw advances at the
    commanded rate and the position integrates the commanded velocity rotated by the
    reference yaw, both from ``start``.

    Args:
      config: problem settings.
      x0: [13] current state.
      v_cmd: [3] body-frame (vx, vy, wz), m/s, m/s, rad/s.
      height: scalar desired CoM height, m.
      start: [3] (x, y, yaw) the reference starts from (m, m, rad); default x0's. A
        controller that holds its own reference passes it here, so that drift from it
        is corrected rather than re-based every tick.

    Returns:
      [N, 13] reference states x_1 .. x_N.
    """
    n = config.horizon
    if start is None:
        start = jnp.stack([x0[POS.start], x0[POS.start + 1], x0[YAW]])
    t = config.dt * jnp.arange(1, n + 1, dtype=jnp.float32)
    yaw = start[2] + v_cmd[2] * t
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    vel = jnp.stack(
        [c * v_cmd[0] - s * v_cmd[1], s * v_cmd[0] + c * v_cmd[1], jnp.zeros(n)], axis=-1
    )
    xy = start[:2] + jnp.cumsum(vel[:, :2], axis=0) * config.dt
    pos = jnp.concatenate([xy, jnp.full((n, 1), height)], axis=-1)
    zeros = jnp.zeros(n)
    rpy = jnp.stack([zeros, zeros, yaw], axis=-1)
    omega = jnp.stack([zeros, zeros, jnp.full(n, v_cmd[2])], axis=-1)
    g = jnp.full((n, 1), -config.gravity)
    return jnp.concatenate([rpy, pos, omega, vel, g], axis=-1).astype(jnp.float32)


def constraint_matrix(config: SrbConfig) -> jax.Array:
    """[20 N, 12 N] constraint rows, block diagonal per foot (4 pyramid rows, then f_z)."""
    mu = config.mu
    foot = np.array(
        [[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu], [0.0, 0.0, 1.0]],
        np.float32,
    )
    blocks = config.horizon * NUM_FEET
    return jnp.asarray(np.kron(np.eye(blocks, dtype=np.float32), foot))


def constraint_bounds(config: SrbConfig, contacts: jax.Array):
    """Bounds of :func:`constraint_matrix`'s rows for a contact schedule.

    Args:
      config: problem settings.
      contacts: [N, 4] contact flags (bool or 0/1) of each foot at each step.

    Returns:
      l, u: [20 N] bounds on the scaled forces (units of m g).
    """
    c = jnp.asarray(contacts, jnp.float32).reshape(-1, 1)
    lower = jnp.concatenate([jnp.full((c.shape[0], 4), -jnp.inf), config.fz_min * c], axis=1)
    upper = jnp.concatenate([jnp.zeros((c.shape[0], 4)), config.fz_max * c], axis=1)
    return lower.reshape(-1), upper.reshape(-1)


def force_scale(config: SrbConfig, body: Body) -> jax.Array:
    """Scalar m g, N: a QP variable times this is a force."""
    return body.mass * config.gravity


@qp_lib.full_float32
def build_qp(
    config: SrbConfig,
    body: Body,
    x0: jax.Array,
    feet: jax.Array,
    contacts: jax.Array,
    x_ref: jax.Array,
) -> qp_lib.QP:
    """The condensed MPC QP over the scaled forces U / (m g).

    Args:
      config: problem settings.
      body: mass properties.
      x0: [13] current state (:func:`make_state`).
      feet: [4, 3] foot positions relative to the centre of mass, world frame, m.
      contacts: [N, 4] contact schedule over the horizon.
      x_ref: [N, 13] reference states (:func:`reference_trajectory`).

    Returns:
      The QP with n = 12 N variables and m = 20 N rows.

    Raises:
      ValueError: an argument has the wrong shape.
    """
    n = config.horizon
    shapes = {
        "x0": (x0, (STATE_SIZE,)),
        "feet": (feet, (NUM_FEET, 3)),
        "contacts": (contacts, (n, NUM_FEET)),
        "x_ref": (x_ref, (n, STATE_SIZE)),
    }
    for name, (arr, shape) in shapes.items():
        if jnp.shape(arr) != shape:
            raise ValueError(
                f"build_qp: {name} has shape {jnp.shape(arr)}, expected {shape} "
                f"(horizon N={n}); vmap over batch axes"
            )
    a, b = continuous_dynamics(body, x0[YAW], feet)
    ad, bd = discretise(a, b, config.dt)
    aqp, bqp = condense(ad, bd, n)
    scale = force_scale(config, body)
    bqp = bqp * scale
    weights = jnp.tile(jnp.asarray(config.weights, jnp.float32), n)
    wb = weights[:, None] * bqp
    reg = config.force_weight * scale * scale
    p = bqp.T @ wb + reg * jnp.eye(config.num_variables, dtype=jnp.float32)
    q = wb.T @ (aqp @ x0 - x_ref.reshape(-1))
    lower, upper = constraint_bounds(config, contacts)
    return qp_lib.QP(P=0.5 * (p + p.T), q=q, A=constraint_matrix(config), l=lower, u=upper)


def rollout(
    config: SrbConfig, body: Body, x0: jax.Array, feet: jax.Array, forces: jax.Array
) -> jax.Array:
    """Predicted states x_1 .. x_N [N, 13] under forces [N, 12] (N) of the discrete model."""
    a, b = continuous_dynamics(body, x0[YAW], feet)
    ad, bd = discretise(a, b, config.dt)

    def step(x, f):
        nxt = ad @ x + bd @ f
        return nxt, nxt

    _, xs = jax.lax.scan(step, x0, forces)
    return xs
