"""Synthetic measured logs with chosen hidden effects, for tests and tutorials.

Commands imitate a 1 Hz navigation policy: each step every axis keeps its command with
probability ``hold``, else draws a new one, uniform in +-limit, or zero with probability
``zero`` (stops and pure turns). The "robot" is an :class:`ExtendedModel` built from the
base Gaussian and the effects.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from legnav_jax.discrepancy.fit import EFFECTS
from legnav_jax.discrepancy.model import AXES, AxisParams, ExtendedModel, sample

PARAM_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "bias": {"offset": (0.03, 0.08)},
    "scale": {"gain": (0.7, 0.85)},
    "heteroscedastic": {"slope": (0.15, 0.3)},
    "coupling": {},  # one signed or |.| term of another axis; see COUPLING_RANGE
    "latency": {"steps": (1, 3)},
    "lag": {"alpha": (0.3, 0.7)},
    "deadband": {"threshold": (0.1, 0.2)},
    "saturation": {"limit": (0.25, 0.35)},
    "heavy_tail": {"dof": (2.0, 4.0)},
    "drift": {"end": (0.6, 0.8)},
    "speed_history": {"k": (0.8, 1.5)},
}
"""Ranges the tests draw hidden parameters from (and whose midpoints are the CLI defaults);
sizes a 1 Hz log of a few thousand steps detects against the Table 2 noise."""

OUTSIDE_VOCABULARY = ("drift", "speed_history")
"""Effects that no extended model expresses, hidden to test what the residual tests and
the learned residual model catch: ``drift`` (the axis's gain falls linearly over the
log's episodes, from 1 to ``end`` times its value: a battery draining over a day) and
``speed_history`` (the axis achieves its command times 1 - k |v_{t-1}| of its own
previous velocity: slower after fast steps)."""

COUPLING_RANGE = (0.15, 0.3)
"""|coefficient| of a synthetic coupling: velocity per unit command (key ``vy``) or per unit
|command| (key ``abs_vy``) of the other axis."""


def coupling_keys(axis: int) -> list[str]:
    """Parameter names of a coupling onto ``axis``: the other axes, signed and |.|."""
    others = [AXES[b] for b in range(3) if b != axis]
    return others + [f"abs_{a}" for a in others]


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    """Synthetic command sequences."""

    limits: tuple[float, float, float] = (0.5, 0.5, 0.5)
    """Command range +-limit per axis; m/s, m/s, rad/s (the seed saturates Spot at 0.5 m/s)."""
    hold: float = 0.5
    """Probability an axis keeps its previous command for another step."""
    zero: float = 0.15
    """Probability a new command of an axis is exactly zero."""


@dataclasses.dataclass(frozen=True)
class EffectSpec:
    """An effect to hide: name, axis index, parameter values (report names, e.g. gain)."""

    name: str
    axis: int
    params: dict[str, float]

    @classmethod
    def parse(cls, text: str) -> EffectSpec:
        """Parses ``NAME[:AXIS[:key=value,...]]``, e.g. ``latency:vx:steps=2``,
        ``coupling:vy:wz=0.2``, ``coupling:vx:abs_wz=-0.2``; missing values take the
        midpoints of PARAM_RANGES."""
        parts = text.split(":")
        name = parts[0]
        if name not in (*EFFECTS, *OUTSIDE_VOCABULARY) or len(parts) > 3:
            raise ValueError(
                f"bad effect {text!r}: use NAME[:AXIS[:key=value,...]] with NAME one of "
                f"{', '.join((*EFFECTS, *OUTSIDE_VOCABULARY))} and AXIS one of {', '.join(AXES)}"
            )
        axis_name = parts[1] if len(parts) > 1 and parts[1] else AXES[0]
        if axis_name not in AXES:
            raise ValueError(f"bad effect {text!r}: axis {axis_name!r} is not one of {AXES}")
        axis = AXES.index(axis_name)
        params = {k: (lo + hi) / 2 for k, (lo, hi) in PARAM_RANGES[name].items()}
        if name == "latency":
            params["steps"] = 2
        if name == "coupling" and not (len(parts) > 2 and parts[2]):
            params[AXES[(axis + 2) % 3]] = sum(COUPLING_RANGE) / 2
        if len(parts) > 2 and parts[2]:
            for item in parts[2].split(","):
                key, sep, value = item.partition("=")
                allowed = coupling_keys(axis) if name == "coupling" else list(PARAM_RANGES[name])
                if not sep or key not in allowed:
                    raise ValueError(
                        f"bad effect {text!r}: parameter {item!r}; {name} takes "
                        f"{', '.join(f'{k}=VALUE' for k in allowed)}"
                    )
                try:
                    params[key] = float(value)
                except ValueError as e:
                    raise ValueError(f"bad effect {text!r}: {value!r} is not a number") from e
        return cls(name, axis, params)

    @classmethod
    def random(cls, name: str, axis: int, rng: np.random.Generator) -> EffectSpec:
        """The effect with parameters drawn from PARAM_RANGES (signs random where symmetric)."""
        if name == "coupling":
            key = coupling_keys(axis)[int(rng.integers(4))]
            return cls(name, axis, {key: float(rng.choice([-1, 1]) * rng.uniform(*COUPLING_RANGE))})
        if name == "latency":
            lo, hi = PARAM_RANGES[name]["steps"]
            return cls(name, axis, {"steps": int(rng.integers(lo, hi + 1))})
        params = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in PARAM_RANGES[name].items()}
        if name == "bias":
            params["offset"] *= float(rng.choice([-1, 1]))
        if name == "scale" and rng.random() < 0.5:
            params["gain"] = 2.0 - params["gain"]  # gains above 1 too
        return cls(name, axis, params)

    def apply(self, p: AxisParams) -> AxisParams:
        """``p`` with this effect set (unchanged for :data:`OUTSIDE_VOCABULARY` effects,
        which :func:`synth` applies to the sampled velocities)."""
        v = self.params
        r = dataclasses.replace
        if self.name in OUTSIDE_VOCABULARY:
            return p
        if self.name == "bias":
            return r(p, bias=p.bias + v["offset"])
        if self.name == "scale":
            return r(p, gain=v["gain"])
        if self.name == "heteroscedastic":
            return r(p, slope=v["slope"])
        if self.name == "coupling":
            c, c_abs = list(p.coupling), list(p.coupling_abs)
            for k, value in v.items():
                if k.startswith("abs_"):
                    c_abs[AXES.index(k[4:])] = value
                else:
                    c[AXES.index(k)] = value
            return r(p, coupling=tuple(c), coupling_abs=tuple(c_abs))
        if self.name == "latency":
            return r(p, delay=int(v["steps"]))
        if self.name == "lag":
            return r(p, alpha=v["alpha"])
        if self.name == "deadband":
            return r(p, deadband=v["threshold"])
        if self.name == "saturation":
            return r(p, saturation=v["limit"])
        return r(p, dof=v["dof"])


def commands(
    rng: np.random.Generator, episodes: int, steps: int, config: CommandConfig = CommandConfig()
) -> np.ndarray:
    """Command sequences [episodes, steps, 3]; m/s, m/s, rad/s."""
    limits = np.asarray(config.limits)
    fresh = rng.uniform(-1.0, 1.0, (episodes, steps, 3)) * limits
    fresh = np.where(rng.random((episodes, steps, 3)) < config.zero, 0.0, fresh)
    keep = rng.random((episodes, steps, 3)) < config.hold
    keep[:, 0] = False
    cmd = np.empty_like(fresh)
    cmd[:, 0] = fresh[:, 0]
    for t in range(1, steps):
        cmd[:, t] = np.where(keep[:, t], cmd[:, t - 1], fresh[:, t])
    return cmd


def hidden_model(base: ExtendedModel, effects: list[EffectSpec]) -> ExtendedModel:
    """The base with every effect applied on its axis."""
    axes = list(base.axes)
    for e in effects:
        axes[e.axis] = e.apply(axes[e.axis])
    return ExtendedModel.from_axes(tuple(axes), base.dt)


def synth(
    base: ExtendedModel,
    effects: list[EffectSpec],
    episodes: int,
    steps: int,
    seed: int,
    config: CommandConfig = CommandConfig(),
) -> tuple[np.ndarray, np.ndarray, ExtendedModel]:
    """A synthetic log.

    Returns:
      (cmd, vel, model): [episodes, steps, 3] commands and achieved velocities, and the
      hidden model that produced them (without the :data:`OUTSIDE_VOCABULARY` effects,
      which it cannot express).
    """
    if episodes < 1 or steps < 2 or not math.isfinite(base.dt):
        raise ValueError(f"need episodes >= 1 and steps >= 2, got {episodes}, {steps}")
    rng = np.random.default_rng(seed)
    model = hidden_model(base, effects)
    cmd = commands(rng, episodes, steps, config)
    vel = sample(model, cmd, rng)
    for e in effects:
        a = e.axis
        if e.name == "drift":
            factor = np.linspace(1.0, e.params["end"], episodes)[:, None]
            vel[..., a] += (factor - 1.0) * model.axes[a].gain * cmd[..., a]
        elif e.name == "speed_history":
            for t in range(1, steps):
                vel[:, t, a] -= e.params["k"] * cmd[:, t, a] * np.abs(vel[:, t - 1, a])
    return cmd, vel, model
