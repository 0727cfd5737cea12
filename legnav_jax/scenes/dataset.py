"""The shipped default scene set, split by scene into train / val / test.

Layouts ship in ``legnav_jax/scenes/data/{train,val,test}.npz`` (built by
``python -m legnav_jax.scenes.dataset build``); each split draws its seeds from its own
range, so no scene is in two splits. Episodes and geodesic fields are generated per
robot when a split is loaded (deterministic, fields cached on disk). Val mirrors the
paper's HM3D + Gibson validation split (110 scenes x 10 episodes, one goal each); train
shares each goal's field among many starts to keep device memory modest.

Generated layout families (:mod:`legnav_jax.scenes.families`) stand in for the shipped
files with ``scenes="families:maze,pillars"``: the split's scene count, drawn round-robin
from the named families (scene ``k`` is family ``k % F``'s scene ``k // F`` of that
split, whose seeds no other split or family shares).

``python -m legnav_jax.bench scenes`` times loading a split cold and warm and the
device lookup.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import zlib
from collections.abc import Sequence
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax.robots import Robot
from legnav_jax.scenes import families, grid, io, layout
from legnav_jax.scenes import workers as workers_lib
from legnav_jax.scenes.episodes import EpisodeConfig, sample_episodes
from legnav_jax.scenes.layout import MAX_BOXES, Layout
from legnav_jax.scenes.types import UNREACHABLE, EpisodeSet, SceneBank, compact

DATA_DIR = Path(__file__).resolve().parent / "data"
"""Folder of the shipped split files."""
DEFAULT_EPISODES = EpisodeConfig()
"""Episode filters of the default set (Habitat's PointNav generator)."""


@dataclasses.dataclass(frozen=True)
class SplitSpec:
    """One split of the default set.

    Attributes:
      num_scenes: scenes shipped in the split.
      first_seed: layout seeds are ``first_seed + k`` for scene ``k``.
      goals_per_scene: goals (and geodesic fields) per scene at the default size.
      episodes_per_goal: starts sampled per goal.
    """

    num_scenes: int
    first_seed: int
    goals_per_scene: int
    episodes_per_goal: int

    @property
    def episodes_per_scene(self) -> int:
        return self.goals_per_scene * self.episodes_per_goal


SPLITS: dict[str, SplitSpec] = {
    "train": SplitSpec(num_scenes=200, first_seed=0, goals_per_scene=4, episodes_per_goal=25),
    "val": SplitSpec(num_scenes=110, first_seed=1_000_000, goals_per_scene=10, episodes_per_goal=1),
    "test": SplitSpec(num_scenes=50, first_seed=2_000_000, goals_per_scene=10, episodes_per_goal=1),
}


def split_path(split: str) -> Path:
    """The shipped file of ``split``."""
    _spec(split)
    return DATA_DIR / f"{split}.npz"


def _spec(split: str) -> SplitSpec:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known splits: {', '.join(SPLITS)}")
    return SPLITS[split]


def _sample_scene(
    job: tuple[Layout, tuple[int, ...]],
    robot: Robot,
    num_goals: int,
    episodes_per_goal: int,
    config: EpisodeConfig,
):
    """Episodes of one (layout, seed) job (a worker's unit of :func:`build_bank`)."""
    lay, scene_seed = job
    return sample_episodes(lay, robot, num_goals, episodes_per_goal, scene_seed, config)


def build_bank(
    layouts: Sequence[Layout],
    robot: Robot,
    episodes_per_scene: int,
    seed: int,
    *,
    episodes_per_goal: int = 1,
    config: EpisodeConfig = DEFAULT_EPISODES,
    workers: int | None = None,
) -> tuple[SceneBank, EpisodeSet]:
    """Samples episodes for ``robot`` in ``layouts`` and stacks everything for the device.

    Scenes are sampled on ``workers`` CPU processes
    (:func:`legnav_jax.scenes.workers.map_scenes`; None: one per core for large sets);
    each scene's episodes depend only on its own seed, so the bank is the same for any
    worker count.

    Args:
      layouts: the scenes (generated, loaded or hand-made).
      robot: the robot whose footprint, inflation and limits shape the episodes.
      episodes_per_scene: episodes in each scene.
      seed: episode seed; scene ``k`` uses ``(seed, robot, layouts[k].seed, k)``.
      episodes_per_goal: starts sharing one goal (and one geodesic field).
      config: episode filters.
      workers: worker processes (None: :func:`~legnav_jax.scenes.workers.default_workers`).

    Returns:
      (bank, episodes): ``bank.boxes`` is [S, MAX_BOXES, 4] when every obstacle is an
      axis-aligned box, else [S, MAX_BOXES, 6] rows (:func:`~legnav_jax.scenes.types.
      compact`); ``bank.geodesic`` is [G, 256, 256] with
      ``G = S * ceil(episodes_per_scene / episodes_per_goal)``; episodes are ordered scene
      by scene, [S * episodes_per_scene].

    Raises:
      ValueError: no layouts or non-positive counts.
    """
    if not layouts:
        raise ValueError("build_bank needs at least one layout")
    if episodes_per_scene < 1 or episodes_per_goal < 1:
        raise ValueError(
            f"episodes_per_scene and episodes_per_goal must be >= 1, got "
            f"{episodes_per_scene}, {episodes_per_goal}"
        )
    num_goals = math.ceil(episodes_per_scene / episodes_per_goal)
    robot_id = zlib.crc32(robot.name.encode())
    sample = functools.partial(
        _sample_scene,
        robot=robot,
        num_goals=num_goals,
        episodes_per_goal=episodes_per_goal,
        config=config,
    )
    jobs = [(lay, (seed, robot_id, lay.seed, k)) for k, lay in enumerate(layouts)]
    sampled = workers_lib.map_scenes(sample, jobs, workers)
    fields, field_scene, scene, field, start, goal, start_geo = [], [], [], [], [], [], []
    offset = 0
    for k, eps in enumerate(sampled):
        keep = slice(0, episodes_per_scene)
        fields.append(eps.fields)
        field_scene.append(np.full(num_goals, k, np.int32))
        scene.append(np.full(episodes_per_scene, k, np.int32))
        field.append(offset + eps.goal_index[keep])
        start.append(eps.start[keep])
        goal.append(eps.goals[eps.goal_index[keep]])
        start_geo.append(eps.start_geodesic[keep])
        offset += num_goals
    bank = SceneBank(
        boxes=jnp.asarray(compact(np.stack([lay.padded(MAX_BOXES) for lay in layouts]))),
        extent=jnp.asarray(np.asarray([lay.extent for lay in layouts], np.float32)),
        geodesic=jnp.asarray(np.concatenate(fields)),
        field_scene=jnp.asarray(np.concatenate(field_scene)),
        resolution=grid.RESOLUTION,
    )
    episodes = EpisodeSet(
        scene=jnp.asarray(np.concatenate(scene)),
        field=jnp.asarray(np.concatenate(field).astype(np.int32)),
        start=jnp.asarray(np.concatenate(start)),
        goal=jnp.asarray(np.concatenate(goal)),
        start_geodesic=jnp.asarray(np.concatenate(start_geo)),
    )
    return bank, episodes


def hand_made_bank(
    lay: Layout, robot: Robot, starts: np.ndarray, goal: np.ndarray
) -> tuple[SceneBank, EpisodeSet]:
    """One scene and episodes placed by hand: every start ([E, 3] x, y, yaw) to one goal
    ([2], m), with the goal's geodesic field on the map inflated by the robot's footprint
    and each start's geodesic distance read from it as sampled episodes' are
    (:func:`geodesic.lookup`) (tests, figures, a user's own start and goal).

    Raises:
      ValueError: a start or the goal the robot cannot stand at, or no path between them.
    """
    from legnav_jax.scenes import geodesic

    starts = np.asarray(starts, np.float32).reshape(-1, 3)
    goal = np.asarray(goal, np.float32).reshape(2)
    free = grid.inflated_free(lay.boxes, lay.extent, robot.footprint.inscribed_radius)
    field = geodesic.distance_fields(free, goal[None], grid.RESOLUTION)  # checks the goal
    cells = grid.point_to_cell(starts[:, :2], grid.RESOLUTION)
    blocked = np.flatnonzero(~free[cells[:, 0], cells[:, 1]])
    if blocked.size:
        raise ValueError(
            f"start {starts[blocked[0], :2].tolist()} is inside an obstacle for {robot.name}"
        )
    lookup = jax.vmap(geodesic.lookup, (None, None, 0))
    start_geodesic = np.asarray(lookup(jnp.asarray(field[0]), grid.RESOLUTION, starts[:, :2]))
    unreachable = np.flatnonzero(start_geodesic >= UNREACHABLE)
    if unreachable.size:
        raise ValueError(f"start {starts[unreachable[0]].tolist()} has no path to the goal")
    bank = SceneBank(
        boxes=jnp.asarray(compact(lay.padded(MAX_BOXES)))[None],
        extent=jnp.asarray([lay.extent], jnp.float32),
        geodesic=jnp.asarray(field),
        field_scene=jnp.zeros(1, jnp.int32),
        resolution=grid.RESOLUTION,
    )
    count = starts.shape[0]
    episodes = EpisodeSet(
        scene=jnp.zeros(count, jnp.int32),
        field=jnp.zeros(count, jnp.int32),
        start=jnp.asarray(starts),
        goal=jnp.asarray(np.tile(goal, (count, 1))),
        start_geodesic=jnp.asarray(start_geodesic, jnp.float32),
    )
    return bank, episodes


def load_split(
    split: str,
    robot: Robot,
    *,
    scenes: str | Path | None = None,
    num_scenes: int | None = None,
    episodes_per_scene: int | None = None,
    seed: int = 0,
    workers: int | None = None,
) -> tuple[SceneBank, EpisodeSet]:
    """Loads a shipped split, or a user's scenes, with episodes for ``robot``.

    Args:
      split: ``"train"``, ``"val"`` or ``"test"`` (with ``scenes``: how many episodes
        each scene gets, and per goal).
      robot: the robot.
      scenes: a user's scenes instead of the split's
        (:func:`legnav_jax.scenes.user_maps.load`: a scene ``.npz``, a ROS map, a JSON
        of shapes or a folder of them), or ``"families:a,b"``: the split of generated
        layout families; None: the shipped split.
      num_scenes: use only the first scenes (tiny CPU runs); all when None.
      episodes_per_scene: override the split's default (val/test 10, train 100).
      seed: episode seed.
      workers: CPU processes that generate layouts and sample episodes (None:
        :func:`~legnav_jax.scenes.workers.default_workers`); results do not depend on it.

    Returns:
      (bank, episodes) as :func:`build_bank`.

    Raises:
      ValueError: unknown split (the message lists the known ones), bad counts, a
        missing or corrupt split file, unusable user scenes (named by
        :mod:`~legnav_jax.scenes.user_maps`) or one where no episode can be sampled for
        the robot.
    """
    spec = _spec(split)
    named = family_names(scenes)
    if named:
        layouts = family_split(named, split, num_scenes, workers)
    elif scenes:
        from legnav_jax.scenes import user_maps

        layouts = user_maps.load(scenes)[:num_scenes]
    else:
        layouts = io.load_scenes(split_path(split))
        if num_scenes is not None:
            if not 1 <= num_scenes <= len(layouts):
                raise ValueError(
                    f"num_scenes must be in [1, {len(layouts)}] for split {split!r}, "
                    f"got {num_scenes}"
                )
            layouts = layouts[:num_scenes]
    eps = spec.episodes_per_scene if episodes_per_scene is None else episodes_per_scene
    try:
        return build_bank(
            layouts,
            robot,
            eps,
            seed,
            episodes_per_goal=min(spec.episodes_per_goal, eps),
            workers=workers,
        )
    except (ValueError, RuntimeError) as err:
        if not scenes or named:
            raise
        raise ValueError(
            f"scenes {scenes}: no reachable episodes for {robot.name} in some scene ({err}); "
            "give it free space the robot fits through (doorways wider than the robot), or "
            "remove the scene"
        ) from err


FAMILY_PREFIX = "families:"
"""``scenes`` value that names generated layout families instead of a path."""


def family_names(scenes: str | Path | None) -> list[str] | None:
    """The families a ``scenes`` value names (``"families:a,b"``), None for a path or
    nothing.

    Raises:
      ValueError: an empty list or an unknown family (the message lists the known ones).
    """
    if not isinstance(scenes, str) or not scenes.startswith(FAMILY_PREFIX):
        return None
    names = [n.strip() for n in scenes[len(FAMILY_PREFIX) :].split(",") if n.strip()]
    unknown = [n for n in names if n not in families.FAMILIES]
    if not names or unknown:
        raise ValueError(
            f"scenes {scenes!r}: name one or more layout families after {FAMILY_PREFIX!r} "
            f"from {', '.join(families.FAMILIES)}" + (f" (unknown: {unknown})" if unknown else "")
        )
    if len(set(names)) != len(names):
        raise ValueError(f"scenes {scenes!r} names a family twice")
    return names


def family_split(
    names: Sequence[str], split: str, num_scenes: int | None = None, workers: int | None = None
) -> list[Layout]:
    """``num_scenes`` (default: the split's) layouts of ``split`` from the families
    ``names``, round-robin (:func:`legnav_jax.scenes.families.mixture_split`), generated
    on ``workers`` CPU processes."""
    count = _spec(split).num_scenes if num_scenes is None else num_scenes
    if count < 1:
        raise ValueError(f"num_scenes must be >= 1, got {count}")
    return families.mixture_split(names, split, count, workers)


def generate_split(split: str, num_scenes: int | None = None) -> list[Layout]:
    """The layouts of ``split`` generated from its seeds (what ``build`` ships)."""
    spec = _spec(split)
    count = spec.num_scenes if num_scenes is None else num_scenes
    return [layout.generate(spec.first_seed + k) for k in range(count)]


def build(out_dir: Path = DATA_DIR) -> list[Path]:
    """Generates every split and writes ``<out_dir>/<split>.npz``."""
    paths = []
    for split in SPLITS:
        path = io.save_scenes(out_dir / f"{split}.npz", generate_split(split))
        print(f"{path}: {SPLITS[split].num_scenes} scenes, {path.stat().st_size / 1e3:.0f} kB")
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m legnav_jax.scenes.dataset")
    sub = parser.add_subparsers(dest="command", required=True)
    p_build = sub.add_parser("build", help="generate and write the shipped split files")
    p_build.add_argument("--out", type=Path, default=DATA_DIR)
    args = parser.parse_args(argv)
    build(args.out)


if __name__ == "__main__":
    main()
