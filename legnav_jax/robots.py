"""Robot registry: ``robots/<name>/params.toml`` -> frozen, hashable parameters.

The navigation facts (the seed's Table 1), the collision footprint and the depth
camera are typed here. Other modules (the MJX backend, controllers) read their own
sections of the same file through :func:`load_section` and type them themselves, so
this module never grows a field per controller.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any

ROBOTS_DIR = Path(__file__).resolve().parent.parent / "robots"


@dataclasses.dataclass(frozen=True)
class NavParams:
    """Navigation limits of one robot (Rethinking Sim2Real, Table 1).

    Attributes:
      success_radius: geodesic distance to the goal that counts as success, m.
      max_steps: episode length limit, in navigation steps.
      max_linear_velocity: limit on |vx| and |vy|, m/s.
      max_angular_velocity: limit on |wz|, rad/s.
      leg_length: the leg scale that Table 1 derives the limits from, m.
      max_lateral_velocity: limit on |vy|, m/s, where it differs from
        ``max_linear_velocity`` (None: the same; 0 for a differential drive, which cannot
        move sideways).
    """

    success_radius: float
    max_steps: int
    max_linear_velocity: float
    max_angular_velocity: float
    leg_length: float
    max_lateral_velocity: float | None = None


@dataclasses.dataclass(frozen=True)
class Footprint:
    """Rectangle the robot occupies on the floor, centred on the body frame, m."""

    length: float
    width: float

    @property
    def inscribed_radius(self) -> float:
        """Largest circle inside the footprint, m (the geodesic map inflation)."""
        return 0.5 * min(self.length, self.width)

    @property
    def circumscribed_radius(self) -> float:
        """Smallest circle around the footprint, m."""
        return 0.5 * math.hypot(self.length, self.width)


@dataclasses.dataclass(frozen=True)
class Camera:
    """Forward-looking depth camera mounted on the body.

    Attributes:
      forward: offset ahead of the body centre, m.
      height: height above the floor, m.
      hfov_deg: horizontal field of view, degrees.
      min_depth: nearest valid depth, m.
      max_depth: farthest valid depth, m.
    """

    forward: float
    height: float
    hfov_deg: float
    min_depth: float
    max_depth: float


@dataclasses.dataclass(frozen=True)
class Robot:
    """Everything legnav_jax knows about one robot, loaded from ``params.toml``."""

    name: str
    nav: NavParams
    footprint: Footprint
    camera: Camera

    @property
    def directory(self) -> Path:
        """Folder of this robot's files (``params.toml``, ``robot.xml``)."""
        return ROBOTS_DIR / self.name

    @property
    def velocity_limits(self) -> tuple[float, float, float]:
        """(vx, vy, wz) limits that scale an action in [-1, 1]^3; m/s, m/s, rad/s."""
        v = self.nav.max_linear_velocity
        lateral = self.nav.max_lateral_velocity
        return (v, v if lateral is None else lateral, self.nav.max_angular_velocity)


def names() -> tuple[str, ...]:
    """The registered robots: every folder of ``robots/`` holding a ``params.toml``."""
    return tuple(sorted(p.parent.name for p in ROBOTS_DIR.glob("*/params.toml")))


def names_with(section: str) -> tuple[str, ...]:
    """The registered robots whose ``params.toml`` has a ``[section]`` table (e.g. the
    legged ones, with ``[locomotion]``, that a walking policy can be trained for)."""
    return tuple(n for n in names() if isinstance(_read(n).get(section), dict))


def _read(name: str) -> dict[str, Any]:
    known = names()
    if name not in known:
        raise ValueError(
            f"unknown robot {name!r}; known robots: {', '.join(known)}. "
            f"Add robots/{name}/params.toml to register a new one."
        )
    path = ROBOTS_DIR / name / "params.toml"
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path} is not valid TOML: {e}") from e


def load_section(name: str, section: str) -> dict[str, Any]:
    """Returns one table of ``robots/<name>/params.toml`` as a plain dict.

    Raises:
      ValueError: the robot is unknown or the file has no such table.
    """
    data = _read(name)
    if section not in data:
        raise ValueError(
            f"robots/{name}/params.toml has no [{section}] table; "
            f"its tables are: {', '.join(k for k, v in data.items() if isinstance(v, dict))}"
        )
    return dict(data[section])


def _typed(cls, name: str, section: str, table: dict[str, Any]):
    fields = {f.name for f in dataclasses.fields(cls)}
    required = {
        f.name
        for f in dataclasses.fields(cls)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    missing = required - table.keys()
    if missing:
        raise ValueError(
            f"robots/{name}/params.toml [{section}] is missing {', '.join(sorted(missing))}"
        )
    return cls(**{k: table[k] for k in fields if k in table})


def load(name: str) -> Robot:
    """Loads a registered robot.

    Args:
      name: robot name, e.g. ``"spot"``; :func:`names` lists them.

    Returns:
      The robot's frozen parameters (hashable, so usable as a static jit argument).

    Raises:
      ValueError: unknown robot (the message lists the known ones) or a malformed file.
    """
    data = _read(name)
    for section in ("nav", "footprint", "camera"):
        if section not in data:
            raise ValueError(f"robots/{name}/params.toml has no [{section}] table")
    return Robot(
        name=name,
        nav=_typed(NavParams, name, "nav", data["nav"]),
        footprint=_typed(Footprint, name, "footprint", data["footprint"]),
        camera=_typed(Camera, name, "camera", data["camera"]),
    )
