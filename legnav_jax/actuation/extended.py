"""The extended actuation model: a base Gaussian plus discrepancy effects, per axis.

For each axis ``a`` of (vx, vy, wz) one control step computes, from the command history:

    x      = v_cmd(t - delay_a)                       # latency (whole command vector)
    m      = clip(deadzone(x_a, deadband_a), +-saturation_a)
    u      = gain_a * m + sum_b (coupling_a[b] x_b + coupling_abs_a[b] |x_b|) + bias_a
    y      = y_prev + alpha_a * (u - y_prev)          # lag (first order; alpha 1 = none)
    v_a    = y + (std0_a + slope_a * |v_cmd_a(t)|) * eps,   eps ~ Student-t(dof_a) or N(0, 1)

With the defaults every effect is off and the model is the Table 2 Gaussian
``v = v_cmd + N(bias, std^2)``. This module is the runtime model the kinematic backend
runs (jittable, no SciPy); ``legnav_jax.discrepancy`` fits it to measured logs and holds
the NumPy twins of its mean response and noise scale for whole logs.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from legnav_jax.actuation.gaussian import GaussianNoise

AXES = ("vx", "vy", "wz")
"""Axis names of a body-velocity vector, in order; m/s, m/s, rad/s."""

MAX_DELAY = 4
"""Longest latency the model represents, control steps (the history holds MAX_DELAY + 1)."""

KIND = "extended_actuation"
"""The JSON ``kind`` of a serialised :class:`ExtendedModel`."""


def _finite_or_none(x: float) -> float | None:
    return None if math.isinf(x) else float(x)


def _none_to_inf(x: float | None) -> float:
    return math.inf if x is None else float(x)


@dataclasses.dataclass(frozen=True)
class AxisParams:
    """Response and noise of one velocity axis; defaults are "no effect"."""

    delay: int = 0
    """Latency: the axis follows the command this many control steps late (0..MAX_DELAY)."""
    deadband: float = 0.0
    """Commands with |x| below this give no motion on the axis; axis units (m/s or rad/s)."""
    saturation: float = math.inf
    """The response clips at +-this command magnitude; axis units; inf = no clipping."""
    gain: float = 1.0
    """Scale: achieved / commanded velocity on the axis (1 = exact tracking)."""
    coupling: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Velocity added per unit command of each axis (vx, vy, wz); own entry must be 0."""
    coupling_abs: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Velocity added per unit |command| of each axis (e.g. slowing down while turning);
    own entry must be 0."""
    bias: float = 0.0
    """Constant offset of the achieved velocity; axis units."""
    alpha: float = 1.0
    """Lag: first-order response y += alpha * (u - y) per step, in (0, 1]; 1 = no lag."""
    std0: float = 0.0
    """Noise scale at zero command; axis units."""
    slope: float = 0.0
    """Heteroscedasticity: noise scale added per unit |command| of the axis (unitless)."""
    dof: float = math.inf
    """Heavy tails: Student-t degrees of freedom of the noise (> 0); inf = Gaussian."""

    def __post_init__(self):
        problems = []
        if not (isinstance(self.delay, int) and 0 <= self.delay <= MAX_DELAY):
            problems.append(f"delay must be an int in 0..{MAX_DELAY}, got {self.delay!r}")
        if len(self.coupling) != 3 or len(self.coupling_abs) != 3:
            problems.append(
                f"coupling and coupling_abs need 3 entries (vx, vy, wz), got "
                f"{self.coupling}, {self.coupling_abs}"
            )
        if not 0.0 < self.alpha <= 1.0:
            problems.append(f"alpha must be in (0, 1], got {self.alpha}")
        if self.deadband < 0 or self.saturation <= 0:
            problems.append(
                f"deadband must be >= 0 and saturation > 0, got {self.deadband}, {self.saturation}"
            )
        if self.std0 < 0 or self.slope < 0 or not self.dof > 0:
            problems.append(
                f"std0, slope must be >= 0 and dof > 0, got {self.std0}, {self.slope}, {self.dof}"
            )
        values = (
            self.deadband,
            self.gain,
            self.bias,
            self.alpha,
            self.std0,
            self.slope,
            *self.coupling,
            *self.coupling_abs,
        )
        if not all(math.isfinite(v) for v in values):
            problems.append(f"parameters must be finite (saturation, dof may be inf): {self}")
        if problems:
            raise ValueError("invalid AxisParams: " + "; ".join(problems))

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        for key in ("coupling", "coupling_abs"):
            d[key] = dict(zip(AXES, map(float, getattr(self, key)), strict=True))
        d["saturation"] = _finite_or_none(self.saturation)
        d["dof"] = _finite_or_none(self.dof)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> AxisParams:
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown axis parameters {sorted(unknown)}")
        d = dict(d)
        for key in ("coupling", "coupling_abs"):
            if key in d:
                c = d[key]
                d[key] = tuple(float(c[a]) for a in AXES) if isinstance(c, dict) else tuple(c)
        for key in ("saturation", "dof"):
            if key in d:
                d[key] = _none_to_inf(d[key])
        if "delay" in d:
            d["delay"] = int(d["delay"])
        return cls(**d)


@struct.dataclass
class ExtendedState:
    """Model state carried between control steps.

    Attributes:
      history: [MAX_DELAY + 1, 3] last commands, newest first; m/s, m/s, rad/s.
      response: [3] noise-free response of the previous step (the lag's memory).
    """

    history: jax.Array
    response: jax.Array


@dataclasses.dataclass(frozen=True)
class ExtendedModel:
    """Base Gaussian composed with discrepancy effects; an ``ActuationModel``."""

    vx: AxisParams = AxisParams()
    """Forward axis (m/s)."""
    vy: AxisParams = AxisParams()
    """Lateral axis (m/s)."""
    wz: AxisParams = AxisParams()
    """Yaw-rate axis (rad/s)."""
    dt: float = 1.0
    """Control step the model was fitted at, s (latency and lag are per step)."""

    def __post_init__(self):
        for i, p in enumerate(self.axes):
            if p.coupling[i] != 0.0 or p.coupling_abs[i] != 0.0:
                raise ValueError(f"{AXES[i]}: coupling to its own command must be 0; use gain")
        if not self.dt > 0:
            raise ValueError(f"dt must be > 0 s, got {self.dt}")

    @property
    def axes(self) -> tuple[AxisParams, AxisParams, AxisParams]:
        return (self.vx, self.vy, self.wz)

    @classmethod
    def from_axes(cls, axes: tuple[AxisParams, ...], dt: float = 1.0) -> ExtendedModel:
        return cls(*axes, dt=dt)

    @classmethod
    def from_gaussian(cls, base: GaussianNoise, dt: float = 1.0) -> ExtendedModel:
        """The extended model equal to a Table 2 Gaussian (every effect off)."""
        return cls.from_axes(
            tuple(
                AxisParams(bias=float(m), std0=float(s))
                for m, s in zip(base.mean, base.std, strict=True)
            ),
            dt,
        )

    def replace_axis(self, axis: int, params: AxisParams) -> ExtendedModel:
        return dataclasses.replace(self, **{AXES[axis]: params})

    def init(self) -> ExtendedState:
        return ExtendedState(
            history=jnp.zeros((MAX_DELAY + 1, 3), jnp.float32),
            response=jnp.zeros((3,), jnp.float32),
        )

    def apply(
        self, mstate: ExtendedState, v_cmd: jax.Array, key: jax.Array
    ) -> tuple[ExtendedState, jax.Array]:
        """One control step.

        Args:
          mstate: the state from :meth:`init` or the previous step.
          v_cmd: [3] commanded (vx, vy, wz); m/s, m/s, rad/s.
          key: PRNG key of this step's noise.

        Returns:
          (mstate, v): the next state and the achieved velocity [3].
        """
        mstate, response = self.mean_step(mstate, v_cmd)
        return mstate, response + self.noise(v_cmd, key)

    def noise(self, v_cmd: jax.Array, key: jax.Array) -> jax.Array:
        """[3] one step's noise: each axis's law (Gaussian or Student-t) times its scale
        std0 + slope |v_cmd|."""
        axes = self.axes
        keys = jax.random.split(key, 3)
        eps = jnp.stack(
            [
                jax.random.normal(k, (), jnp.float32)
                if math.isinf(p.dof)
                else jax.random.t(k, p.dof, (), jnp.float32)
                for k, p in zip(keys, axes, strict=True)
            ]
        )
        std0 = jnp.array([p.std0 for p in axes], jnp.float32)
        slope = jnp.array([p.slope for p in axes], jnp.float32)
        return (std0 + slope * jnp.abs(jnp.asarray(v_cmd, jnp.float32))) * eps

    def mean_step(self, mstate: ExtendedState, v_cmd: jax.Array) -> tuple[ExtendedState, jax.Array]:
        """One control step without noise: (next state, noise-free response [3])."""
        v_cmd = jnp.asarray(v_cmd, jnp.float32)
        history = jnp.concatenate([v_cmd[None], mstate.history[:-1]], 0)
        axes = self.axes
        delayed = history[jnp.array([p.delay for p in axes])]  # [3 axes, 3 command axes]
        own = jnp.diagonal(delayed)

        def f32(name: str) -> jax.Array:
            return jnp.array([getattr(p, name) for p in axes], jnp.float32)

        moving = jnp.where(jnp.abs(own) < f32("deadband"), 0.0, own)
        clipped = jnp.clip(moving, -f32("saturation"), f32("saturation"))
        coupling = jnp.array([p.coupling for p in axes], jnp.float32)
        coupling_abs = jnp.array([p.coupling_abs for p in axes], jnp.float32)
        cross = jnp.sum(coupling * delayed + coupling_abs * jnp.abs(delayed), 1)
        target = f32("gain") * clipped + cross + f32("bias")
        response = mstate.response + f32("alpha") * (target - mstate.response)
        return ExtendedState(history=history, response=response), response

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": KIND,
            "dt": self.dt,
            "axes": {a: p.to_dict() for a, p in zip(AXES, self.axes, strict=True)},
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ExtendedModel:
        if d.get("kind") != KIND:
            raise ValueError(f"expected kind {KIND!r}, got {d.get('kind')!r}")
        axes = d["axes"]
        missing = [a for a in AXES if a not in axes]
        if missing:
            raise ValueError(f"axes {missing} missing; need {list(AXES)}")
        return cls.from_axes(tuple(AxisParams.from_dict(axes[a]) for a in AXES), float(d["dt"]))
