"""The environment factors a legged robot is simulated with, their randomisation, and their
layout as a privileged observation (RMA's e_t).

The factors of an episode (:class:`Factors`): foot-floor friction scale, a payload on the
trunk and where it sits, the strength of each motor, and the height scale of a rough
height-field floor. A :class:`Randomization` gives each a uniform range, drawn at every
reset by :func:`legnav_jax.envs.mjx_robot.randomize`. This module needs no MuJoCo, so
the kinematic backend reports the nominal factors without importing it.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct

NUM_MOTORS = 12
"""Motors of a quadruped: 4 legs x (abduction, hip, knee), in ``robot_model``'s joint
order."""

NUM_FACTORS = 17
"""Length of :func:`privileged_factors` (RMA's e_t): payload mass and (x, y) (3), motor
strengths (12), friction (1), local terrain height (1)."""


@struct.dataclass
class Factors:
    """The environment factors of one episode (what the simulator applies).

    Attributes:
      friction: [] scale of the foot and floor sliding friction (1: the model's).
      payload: [] extra mass on the trunk, kg.
      payload_pos: [2] (x, y) of the payload in the trunk frame, at the trunk's centre of
        mass height, m.
      motor_strength: [12] scale of every joint's torque (1: the commanded torque).
      terrain_scale: [] height of a unit terrain value, m (0: flat; needs a height field).
    """

    friction: jax.Array
    payload: jax.Array
    payload_pos: jax.Array
    motor_strength: jax.Array
    terrain_scale: jax.Array


def nominal_factors() -> Factors:
    """The factors of the model as written: no payload, full motors, flat floor."""
    f32 = jnp.float32
    return Factors(
        friction=f32(1.0),
        payload=f32(0.0),
        payload_pos=jnp.zeros(2, f32),
        motor_strength=jnp.ones(NUM_MOTORS, f32),
        terrain_scale=f32(0.0),
    )


def privileged_factors(factors: Factors, terrain_height: jax.Array) -> jax.Array:
    """[17] float32 RMA's e_t: payload mass (kg) and its (x, y) (m), the 12 motor
    strengths, the friction scale, and the terrain height under the trunk (m)."""
    return jnp.concatenate(
        [
            factors.payload[None],
            factors.payload_pos,
            factors.motor_strength,
            factors.friction[None],
            jnp.asarray(terrain_height, jnp.float32)[None],
        ]
    ).astype(jnp.float32)


NOMINAL_PRIVILEGED = (0.0, 0.0, 0.0, *([1.0] * NUM_MOTORS), 1.0, 0.0)
"""[17] :func:`privileged_factors` of :func:`nominal_factors` on flat ground."""


@dataclasses.dataclass(frozen=True)
class Randomization:
    """Uniform ranges (low, high) of the factors drawn at every reset; low == high
    fixes a factor (the default: the model as written).

    Attributes:
      friction: friction scale.
      payload: payload mass, kg.
      payload_x: payload x in the trunk frame, m.
      payload_y: payload y in the trunk frame, m.
      motor_strength: every motor's strength scale, drawn per joint.
      terrain_scale: terrain height scale, m (above 0 needs a height-field floor).
    """

    friction: tuple[float, float] = (1.0, 1.0)
    payload: tuple[float, float] = (0.0, 0.0)
    payload_x: tuple[float, float] = (0.0, 0.0)
    payload_y: tuple[float, float] = (0.0, 0.0)
    motor_strength: tuple[float, float] = (1.0, 1.0)
    terrain_scale: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        for field in dataclasses.fields(self):
            low, high = getattr(self, field.name)
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(
                    f"Randomization {field.name} needs finite low <= high, got ({low}, {high})"
                )
        if self.friction[0] <= 0 or self.motor_strength[0] <= 0:
            raise ValueError(
                "Randomization friction and motor_strength scales must be > 0, got "
                f"{self.friction} and {self.motor_strength}"
            )
        if self.payload[0] < 0 or self.terrain_scale[0] < 0:
            raise ValueError(
                "Randomization payload and terrain_scale must be >= 0, got "
                f"{self.payload} and {self.terrain_scale}"
            )

    @property
    def rough(self) -> bool:
        """Some episodes get a rough floor (a height field is needed)."""
        return self.terrain_scale[1] > 0


RANDOMIZATIONS: dict[str, Randomization] = {
    "none": Randomization(),
    # Coupling Vision and Proprioception, supplement section 2: friction 0.1-2.1,
    # payload 1.2-6.0 kg, rough-terrain z-scale 0.01-0.23 m, drawn uniformly over the
    # listed ranges. The payload sits within +-0.1 m of the trunk's centre (RMA: "mass and
    # its position"; A1's trunk is 0.27 m long), motors at 90-110% of their strength
    # (RMA's range).
    "seed": Randomization(
        friction=(0.1, 2.1),
        payload=(1.2, 6.0),
        payload_x=(-0.1, 0.1),
        payload_y=(-0.1, 0.1),
        motor_strength=(0.9, 1.1),
        terrain_scale=(0.01, 0.23),
    ),
    # The hard conditions that navigation is compared over (the advisor's and the whole
    # system's evaluations), one factor fixed each, the others as written: the rough
    # floor and the low friction of the RMA tracking benchmark (0.15 m, 0.2) and the top
    # of the seed's payload range (6 kg at the trunk's centre).
    "rough": Randomization(terrain_scale=(0.15, 0.15)),
    "slippery": Randomization(friction=(0.2, 0.2)),
    "payload": Randomization(payload=(6.0, 6.0)),
}
"""Named randomisations (``--randomize NAME``); ``none`` is the flat, nominal world."""

HARD_CONDITIONS = ("none", "rough", "slippery", "payload")
"""The conditions navigation is compared over: flat, then the three hard ones."""


def get_randomization(name: str) -> Randomization:
    """A named randomisation; raises ValueError naming the known ones."""
    if name not in RANDOMIZATIONS:
        raise ValueError(f"unknown randomization {name!r}; use one of {', '.join(RANDOMIZATIONS)}")
    return RANDOMIZATIONS[name]
