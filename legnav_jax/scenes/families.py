"""Layout families: scene generators that differ in topology and obstacle shape.

A policy trained on one kind of scene learns that kind's shortcuts (Manhattan rooms, one
doorway per wall), so training samples a mixture of families, each a function
``generate(seed, config) -> Layout`` registered in :data:`FAMILIES`:

- ``rooms``: :func:`legnav_jax.scenes.layout.generate` (rooms by recursive splitting).
- ``pillars``: an open hall, rectangular, L- or U-shaped (a solid block fills the cut-out),
  with a grid of round columns and scattered round and turned clutter.
- ``angled``: a hall cut by straight partition walls at oblique angles (turned thin
  boxes, each with one or two doorways) and furnished with turned boxes and round tables.
- ``maze``: a perfect grid maze (a random spanning tree of cells, depth first): corridors
  at least 1.1 m wide, many dead ends, winding geodesic paths.
- ``aisles``: a warehouse: rows of shelves with cross aisles, the whole shelf grid turned
  by a random yaw inside the hall.
- ``loop``: a ring corridor around one or two solid cores (a cylinder, a turned box, a
  star of turned squares or a turned stadium), narrowed by wall stubs and clutter, so
  every goal has two ways round.

Every layout of the new families has the outer walls as four boxes (as ``layout.generate``
does), at most ``MAX_BOXES`` rows inside ``[0, extent]`` and sides in
``extent_range`` (within [6, 12.8] m), and, checked while it is built:

- two obstacles either touch (wall joints, a block against a wall) or stand at least
  ``min_gap`` apart, so every passage between them is at least that wide;
- no square of half-side ``cylinder_window`` (the MJX backend's 1.5 m window) meets more
  than ``max_cylinders`` (its 4 pillar slots) cylinders;
- the free space inflated by each of ``clearance_radii`` is one connected region, and the
  one of the largest radius covers at least ``min_free_fraction`` of the floor.

A try that fails draws again from the same generator, so a layout is deterministic from
its seed; ``max_attempts`` failed tries raise ValueError.

Seeds: family ``f`` (with ``FAMILIES[f].seed_offset``, index times
:data:`FAMILY_SEED_STRIDE`) gives scene ``k`` of split ``s`` seed ``seed_offset +
SPLIT_FIRST_SEEDS[s] + k`` (:func:`family_seed`), so no two families or splits share a
seed; ``rooms`` has offset 0, so its splits are the shipped ones
(``legnav_jax.scenes.dataset.SPLITS``). :func:`mixture` picks the family round-robin:
scene ``k`` of a split's mixture of ``F`` families is family ``k % F``'s scene ``k // F``
of that split.

This module is the registry, the seeds and the mixture; the checks and the scene builder
live in :mod:`legnav_jax.scenes.family_geometry`, the new families' configs and
generators in :mod:`legnav_jax.scenes.family_generators` (both re-exported here).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import Any

from legnav_jax.scenes import layout
from legnav_jax.scenes import workers as workers_lib
from legnav_jax.scenes.family_generators import (
    CORE_SHAPES,
    AislesConfig,
    AngledConfig,
    LoopConfig,
    MazeConfig,
    PillarsConfig,
    generate_aisles,
    generate_angled,
    generate_loop,
    generate_maze,
    generate_pillars,
)
from legnav_jax.scenes.family_geometry import MIN_EXTENT, FamilyConfig
from legnav_jax.scenes.layout import Layout, LayoutConfig

__all__ = [
    "CORE_SHAPES",
    "FAMILIES",
    "FAMILY_SEED_STRIDE",
    "MIN_EXTENT",
    "SPLIT_FIRST_SEEDS",
    "SPLIT_SIZE",
    "AislesConfig",
    "AngledConfig",
    "Family",
    "FamilyConfig",
    "LoopConfig",
    "MazeConfig",
    "PillarsConfig",
    "family_seed",
    "family_split",
    "generate",
    "generate_aisles",
    "generate_angled",
    "generate_loop",
    "generate_maze",
    "generate_pillars",
    "get_family",
    "mixture",
    "mixture_split",
]

FAMILY_SEED_STRIDE = 10_000_000
"""Seeds per family: family ``i`` owns ``[i * stride, (i + 1) * stride)``."""
SPLIT_FIRST_SEEDS = {"train": 0, "val": 1_000_000, "test": 2_000_000}
"""First seed of each split within a family (``dataset.SPLITS``' ``first_seed``)."""
SPLIT_SIZE = 1_000_000
"""Most scenes of one split of one family."""


def _rooms(seed: int, config: LayoutConfig) -> Layout:
    try:
        return layout.generate(seed, config)
    except RuntimeError as err:
        raise ValueError(f"family 'rooms': {err}") from err


@dataclasses.dataclass(frozen=True)
class Family:
    """One layout generator.

    Attributes:
      name: the registry key.
      description: one line on what its scenes look like.
      generate: ``generate(seed, config) -> Layout``, deterministic from the seed;
        ValueError when no valid layout is found.
      config: its default config (a frozen dataclass).
      seed_offset: first seed of the family's range (index x ``FAMILY_SEED_STRIDE``).
    """

    name: str
    description: str
    generate: Callable[[int, Any], Layout]
    config: Any
    seed_offset: int


_SPECS = (
    (
        "rooms",
        "rooms by recursive splitting, doorways, corridors, furniture",
        _rooms,
        LayoutConfig(),
    ),
    (
        "pillars",
        "open hall (rectangle, L or U) with a grid of round columns and round/turned clutter",
        generate_pillars,
        PillarsConfig(),
    ),
    (
        "angled",
        "hall cut by oblique partition walls with doorways; turned furniture, round tables",
        generate_angled,
        AngledConfig(),
    ),
    (
        "maze",
        "perfect grid maze: corridors >= 1.1 m wide, dead ends, winding paths",
        generate_maze,
        MazeConfig(),
    ),
    (
        "aisles",
        "warehouse: parallel shelf rows with cross aisles, the grid turned by a random yaw",
        generate_aisles,
        AislesConfig(),
    ),
    (
        "loop",
        "ring corridor around one or two solid cores (round, box, star, stadium)",
        generate_loop,
        LoopConfig(),
    ),
)
FAMILIES: dict[str, Family] = {
    name: Family(name, description, gen, config, index * FAMILY_SEED_STRIDE)
    for index, (name, description, gen, config) in enumerate(_SPECS)
}
"""The layout families by name; a family's index (its seed range) never changes, so new
families go at the end."""


def get_family(name: str) -> Family:
    """The family ``name``; ValueError listing the known ones otherwise."""
    if name not in FAMILIES:
        raise ValueError(f"unknown layout family {name!r}; known families: {', '.join(FAMILIES)}")
    return FAMILIES[name]


def generate(family: str, seed: int) -> Layout:
    """The layout of ``seed`` in ``family`` under its default config (deterministic).

    Raises:
      ValueError: an unknown family, a negative seed, or no valid layout.
    """
    fam = get_family(family)
    return fam.generate(seed, fam.config)


def family_seed(family: str, split: str, index: int) -> int:
    """Seed of scene ``index`` of ``split`` in ``family``: its offset plus the split's
    first seed plus ``index``; unique over families, splits and indices."""
    fam = get_family(family)
    if split not in SPLIT_FIRST_SEEDS:
        raise ValueError(f"unknown split {split!r}; known splits: {', '.join(SPLIT_FIRST_SEEDS)}")
    if not 0 <= index < SPLIT_SIZE:
        raise ValueError(f"scene index must be in [0, {SPLIT_SIZE}), got {index}")
    return fam.seed_offset + SPLIT_FIRST_SEEDS[split] + index


def family_split(family: str, split: str, num_scenes: int) -> list[Layout]:
    """The first ``num_scenes`` layouts of ``split`` in ``family`` (seeds :func:`family_seed`)."""
    if num_scenes < 1:
        raise ValueError(f"num_scenes must be >= 1, got {num_scenes}")
    return [generate(family, family_seed(family, split, k)) for k in range(num_scenes)]


def mixture(seed: int, families: Sequence[str]) -> Layout:
    """The layout of ``seed`` in a round-robin mixture of ``families``.

    ``seed = base + k`` with ``base`` a multiple of ``SPLIT_SIZE`` (a split's first seed)
    and ``k < SPLIT_SIZE``: family ``families[k % F]``'s scene ``k // F`` of that range,
    i.e. seed ``seed_offset + base + k // F``. So the mixture of a split is the first
    scenes of each family's split, interleaved, and the splits stay apart.

    Raises:
      ValueError: no or unknown families, a seed outside [0, FAMILY_SEED_STRIDE), or no
        valid layout.
    """
    if not families:
        raise ValueError(
            f"mixture needs at least one family; known families: {', '.join(FAMILIES)}"
        )
    for name in families:
        get_family(name)
    if not 0 <= int(seed) < FAMILY_SEED_STRIDE:
        raise ValueError(f"seed must be in [0, {FAMILY_SEED_STRIDE}), got {seed}")
    k = int(seed) % SPLIT_SIZE
    name = families[k % len(families)]
    return generate(name, FAMILIES[name].seed_offset + int(seed) - k + k // len(families))


def mixture_split(
    families: Sequence[str], split: str, num_scenes: int, workers: int | None = None
) -> list[Layout]:
    """The first ``num_scenes`` layouts of ``split`` of the mixture of ``families``,
    generated on ``workers`` CPU processes (:func:`legnav_jax.scenes.workers.map_scenes`;
    the same layouts for any count)."""
    if split not in SPLIT_FIRST_SEEDS:
        raise ValueError(f"unknown split {split!r}; known splits: {', '.join(SPLIT_FIRST_SEEDS)}")
    for name in families:  # named errors here rather than from a worker
        get_family(name)
    seeds = [SPLIT_FIRST_SEEDS[split] + k for k in range(num_scenes)]
    make = functools.partial(mixture, families=tuple(families))
    return workers_lib.map_scenes(make, seeds, workers)
