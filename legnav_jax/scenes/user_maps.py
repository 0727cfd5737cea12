"""A user's own scenes: the project's ``.npz``, a ROS ``map_server`` map, a JSON of boxes.

``load(PATH)`` returns :class:`~legnav_jax.scenes.layout.Layout` s from

* a scene collection ``.npz`` (:mod:`legnav_jax.scenes.io`, what ``dataset build``
  writes);
* a ROS map: the ``map_server`` YAML (``image``, ``resolution``, ``origin``, ``negate``,
  ``occupied_thresh``, ``free_thresh``) and its PGM/PNG occupancy image, the format every
  ROS robot's SLAM already saves. Pixels are classified as ROS does (occupancy
  p = (255 - v) / 255, or v / 255 with ``negate``): occupied above ``occupied_thresh``,
  free below ``free_thresh``, unknown between. The map is cropped to its free cells' bounding
  box in a ring of one obstacle cell (so the scene is closed; its frame starts at that
  corner), unknown counts as an obstacle (a robot cannot plan through it), and the
  occupied cells are merged into as few axis-aligned boxes as a greedy row-run merge
  finds;
* a JSON of shapes: ``{"scenes": [{"extent": [w, d], "boxes": [[x0, y0, x1, y1], ...],
  "turned_boxes": [[x, y, half_x, half_y, yaw], ...], "cylinders": [[x, y, radius], ...]}]}``
  (m and rad; ``boxes`` axis-aligned, ``turned_boxes`` centred at (x, y) and turned by yaw
  counter-clockwise; every list optional; or one scene object without the outer list);
* a folder: every such file in it, in name order.

Every problem gets an error that names it and the fix: a map larger than the geodesic
grid (:data:`~legnav_jax.scenes.grid.MAX_EXTENT` per side), more boxes than a scene holds
(:data:`~legnav_jax.scenes.layout.MAX_BOXES`), a resolution it cannot use, a rotated
origin, no free space. Episodes are sampled for these scenes as for the shipped splits
(``--scenes`` of ``train`` and ``eval``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from legnav_jax.scenes import grid, io
from legnav_jax.scenes.layout import MAX_BOXES, Layout
from legnav_jax.scenes.types import as_rows, cylinder, turned_box

RESOLUTION_RANGE = (0.01, 0.2)
"""Map resolutions (m per pixel) a ROS map may have: finer is noise at the 5 cm geodesic
grid's scale, coarser cannot draw a doorway for A1 (0.3 m wide) with a cell to spare."""
ROS_KEYS = ("image", "resolution", "origin")
SUFFIXES = (".npz", ".yaml", ".yml", ".json")


def merge_cells(occupied: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Occupied cells [H, W] (row = y, column = x) as (col0, row0, col1, row1) boxes,
    half-open: each row's runs, merged with the identical runs of the rows above."""
    open_runs: dict[tuple[int, int], int] = {}  # (col0, col1) -> first row
    boxes = []
    for row in range(occupied.shape[0] + 1):
        runs = set()
        if row < occupied.shape[0]:
            line = np.concatenate([[False], occupied[row], [False]])
            edges = np.flatnonzero(np.diff(line.astype(np.int8)))
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)}
        for run in list(open_runs):
            if run not in runs:
                boxes.append((run[0], open_runs.pop(run), run[1], row))
        for run in runs:
            open_runs.setdefault(run, row)
    return sorted(boxes, key=lambda b: (b[1], b[0]))


def _ros_map(path: Path, seed: int) -> Layout:
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"ROS map {path} is not valid YAML: {err}") from err
    if not isinstance(meta, dict) or any(k not in meta for k in ROS_KEYS):
        raise ValueError(f"ROS map {path} needs the map_server keys {list(ROS_KEYS)}")
    resolution = float(meta["resolution"])
    lo, hi = RESOLUTION_RANGE
    if not lo <= resolution <= hi:
        raise ValueError(
            f"ROS map {path}: resolution {resolution} m/pixel is outside [{lo}, {hi}]; "
            "re-save the map at a resolution in that range (map_server's map_saver, or "
            "resample the image and scale resolution accordingly)"
        )
    origin = [float(v) for v in meta["origin"]]
    if len(origin) != 3 or abs(origin[2]) > 1e-6:
        raise ValueError(
            f"ROS map {path}: origin {meta['origin']} has a yaw; only maps with yaw 0 load "
            "(rotate the image so that its axes are the map frame's)"
        )
    image_path = (path.parent / str(meta["image"])).resolve()
    if not image_path.is_file():
        raise ValueError(f"ROS map {path}: its image {image_path} does not exist")
    pixels = np.asarray(Image.open(image_path).convert("L"), np.float64)
    occupancy = pixels / 255.0 if int(meta.get("negate", 0)) else (255.0 - pixels) / 255.0
    occupied_thresh = float(meta.get("occupied_thresh", 0.65))
    free_thresh = float(meta.get("free_thresh", 0.196))
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise ValueError(
            f"ROS map {path}: needs 0 <= free_thresh < occupied_thresh <= 1, got "
            f"{free_thresh}, {occupied_thresh}"
        )
    free = np.flipud(occupancy < free_thresh)  # image row 0 is the top: y grows upwards
    if not free.any():
        raise ValueError(
            f"ROS map {path}: no pixel is free (occupancy below free_thresh {free_thresh}); "
            "check negate and the thresholds"
        )
    rows, cols = np.flatnonzero(free.any(1)), np.flatnonzero(free.any(0))
    # The free space's bounding box in a ring of obstacle cells: the scene is closed.
    free = np.pad(free[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1], 1)
    extent = (free.shape[1] * resolution, free.shape[0] * resolution)
    if max(extent) > grid.MAX_EXTENT + 1e-9:
        raise ValueError(
            f"ROS map {path}: its free space spans {extent[0]:.2f} x {extent[1]:.2f} m; the "
            f"geodesic grid holds at most {grid.MAX_EXTENT:.1f} m a side: crop the map to the "
            "area to navigate"
        )
    cells = merge_cells(~free)  # occupied and unknown alike
    if len(cells) > MAX_BOXES:
        raise ValueError(
            f"ROS map {path}: its obstacles merge into {len(cells)} boxes, more than the "
            f"{MAX_BOXES} a scene holds; simplify the map (straighten walls, erase speckle "
            "and furniture you do not need) or crop it"
        )
    boxes = np.asarray(cells, np.float64) * resolution
    return Layout(boxes.astype(np.float32), extent, seed)


def _json_scenes(path: Path, seed: int) -> list[Layout]:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"scene file {path} is not valid JSON: {err}") from err
    scenes = data.get("scenes", [data]) if isinstance(data, dict) else None
    if not scenes or not all(isinstance(s, dict) for s in scenes):
        raise ValueError(
            f'scene file {path}: expected {{"scenes": [{{"extent": [w, d], "boxes": '
            "[[x0, y0, x1, y1], ...]}]} (m)"
        )
    layouts = []
    for k, scene in enumerate(scenes):
        try:
            rows = _json_rows(scene)
        except (TypeError, ValueError) as err:
            raise ValueError(f"scene file {path}: scene {k}: {err}") from err
        extent = scene.get("extent")
        if extent is None or len(extent) != 2:
            raise ValueError(f"scene file {path}: scene {k} needs an extent [width, depth] in m")
        try:
            layouts.append(Layout(rows, tuple(extent), seed + k))
        except ValueError as err:
            raise ValueError(f"scene file {path}: scene {k}: {err}") from err
    return layouts


JSON_SHAPES = {"boxes": 4, "turned_boxes": 5, "cylinders": 3}
"""The JSON keys of a scene's obstacles and the numbers each entry has."""


def _json_rows(scene: dict) -> np.ndarray:
    """[n, 6] obstacle rows of one JSON scene object (see the module docstring)."""
    unknown = sorted(set(scene) - set(JSON_SHAPES) - {"extent"})
    if unknown:
        raise ValueError(f"unknown keys {unknown}; a scene has extent, {', '.join(JSON_SHAPES)}")
    lists = {}
    for key, width in JSON_SHAPES.items():
        values = np.asarray(scene.get(key, []), np.float64)
        if values.size and (values.ndim != 2 or values.shape[1] != width):
            raise ValueError(
                f"{key} must be a list of [{width}]-number entries, got {values.shape}"
            )
        lists[key] = values.reshape(-1, width)
    boxes = lists["boxes"]
    if (boxes[:, 2:] <= boxes[:, :2]).any():
        raise ValueError("boxes with x1 <= x0 or y1 <= y0")
    if (lists["turned_boxes"][:, 2:4] <= 0).any() or (lists["cylinders"][:, 2] <= 0).any():
        raise ValueError("turned_boxes need half sizes > 0 and cylinders a radius > 0 (m)")
    rows = [as_rows(boxes.astype(np.float32))]
    rows += [turned_box(*t) for t in lists["turned_boxes"]]
    rows += [cylinder(*c) for c in lists["cylinders"]]
    return np.vstack([np.reshape(r, (-1, 6)) for r in rows]).astype(np.float32)


def load(path: str | Path) -> list[Layout]:
    """The scenes at ``path`` (see the module docstring).

    Raises:
      ValueError: a missing path, an unknown format, or a scene that cannot be used.
    """
    path = Path(path).expanduser()
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix in SUFFIXES)
        if not files:
            raise ValueError(f"scene folder {path} holds no {', '.join(SUFFIXES)} files")
        return [layout for f in files for layout in load(f)]
    if not path.exists():
        raise ValueError(f"scenes {path} do not exist")
    seed = 3_000_000 + sum(path.name.encode())  # an id for the episode seeds, per file
    if path.suffix == ".npz":
        return io.load_scenes(path)
    if path.suffix in (".yaml", ".yml"):
        return [_ros_map(path, seed)]
    if path.suffix == ".json":
        return _json_scenes(path, seed)
    raise ValueError(
        f"scenes {path}: unknown format {path.suffix!r}; use a scene .npz, a ROS map .yaml "
        "(with its image) or a .json of shapes"
    )
