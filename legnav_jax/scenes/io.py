"""Scene collections on disk: one ``.npz`` per collection, validated on load.

Keys: ``version`` ([] int32, :data:`FORMAT_VERSION`), ``boxes`` ([S, MAX_BOXES, 6] float32
obstacle rows of :mod:`legnav_jax.scenes.types`, padded with PAD_BOX after each scene's
real obstacles), ``extent`` ([S, 2] float32, m) and ``seeds`` ([S] int64). Version 1 files
(``[S, MAX_BOXES, 4]`` axis-aligned boxes) still load.
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from legnav_jax.scenes import grid
from legnav_jax.scenes.layout import MAX_BOXES, Layout
from legnav_jax.scenes.types import BOX_COLUMNS, PAD_BOX, as_rows, bounds, check_rows

FORMAT_VERSION = 2
"""Version of the file layout; bumped on any change to the keys or their meaning."""
COLUMNS = {1: 4, 2: BOX_COLUMNS}
"""Numbers per obstacle row in each readable version."""
KEYS = ("version", "boxes", "extent", "seeds")
REBUILD_HINT = "regenerate with: python -m legnav_jax.scenes.dataset build"


def save_scenes(path: str | Path, layouts: Sequence[Layout]) -> Path:
    """Writes ``layouts`` to ``path`` (compressed ``.npz``, atomically).

    Returns:
      The path written.
    """
    path = Path(path)
    if not layouts:
        raise ValueError("save_scenes needs at least one layout")
    boxes = np.stack([lay.padded(MAX_BOXES) for lay in layouts]).astype(np.float32)
    extent = np.asarray([lay.extent for lay in layouts], np.float32)
    seeds = np.asarray([lay.seed for lay in layouts], np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(
                f, version=np.int32(FORMAT_VERSION), boxes=boxes, extent=extent, seeds=seeds
            )
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _fail(path: Path, problem: str) -> ValueError:
    return ValueError(f"scene file {path}: {problem}; {REBUILD_HINT}")


def _read(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        return {}
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise _fail(path, f"not a readable .npz file ({e})") from e


def _validate(path: Path, data: dict[str, np.ndarray]) -> None:
    if sorted(data) != sorted(KEYS):
        raise _fail(path, f"keys are {sorted(data)}, expected {sorted(KEYS)}")
    version = data["version"]
    if version.shape != () or not np.issubdtype(version.dtype, np.integer):
        raise _fail(path, f"version must be an integer scalar, got {version.dtype}{version.shape}")
    if int(version) not in COLUMNS:
        raise _fail(path, f"format version {int(version)}, this code reads {sorted(COLUMNS)}")
    boxes, extent, seeds = data["boxes"], data["extent"], data["seeds"]
    width = COLUMNS[int(version)]
    if boxes.dtype != np.float32 or boxes.ndim != 3 or boxes.shape[1:] != (MAX_BOXES, width):
        got = f"{boxes.dtype}{boxes.shape}"
        raise _fail(path, f"boxes must be float32 [S, {MAX_BOXES}, {width}], got {got}")
    boxes = as_rows(boxes)
    num = boxes.shape[0]
    if extent.dtype != np.float32 or extent.shape != (num, 2):
        raise _fail(path, f"extent must be float32 [{num}, 2], got {extent.dtype}{extent.shape}")
    if not np.issubdtype(seeds.dtype, np.integer) or seeds.shape != (num,):
        raise _fail(path, f"seeds must be integer [{num}], got {seeds.dtype}{seeds.shape}")
    if num == 0:
        raise _fail(path, "holds no scenes")
    if not (np.all(np.isfinite(boxes)) and np.all(np.isfinite(extent))):
        raise _fail(path, "boxes or extent contain NaN or inf")
    if np.any(extent <= 0) or np.any(extent > grid.MAX_EXTENT + 1e-5):
        raise _fail(path, f"an extent lies outside (0, {grid.MAX_EXTENT}] m")
    pad = np.all(boxes == PAD_BOX, axis=-1)
    for s in range(num):
        count = int(np.sum(~pad[s]))
        if np.any(pad[s, :count]):
            raise _fail(path, f"scene {s} has padding rows before real boxes")
        try:
            real = bounds(check_rows(boxes[s, :count]))
        except ValueError as err:
            raise _fail(path, f"scene {s}: {err}") from err
        tol = 1e-4
        if np.any(real[:, :2] < -tol) or np.any(real[:, 2:] > extent[s] + tol):
            raise _fail(path, f"scene {s} has a box outside its extent {tuple(extent[s])}")


def load_scenes(path: str | Path) -> list[Layout]:
    """Reads and validates a scene collection.

    Raises:
      ValueError: the file is missing, unreadable, has the wrong keys, shapes, dtypes or
        version, NaNs, or boxes outside the extent; the message names the file, the
        problem and how to rebuild it.
    """
    path = Path(path)
    data = _read(path)
    if not data and not path.is_file():
        raise _fail(path, "file not found")
    _validate(path, data)
    boxes = as_rows(data["boxes"])
    pad = np.all(boxes == PAD_BOX, axis=-1)
    return [
        Layout(boxes[s, ~pad[s]], tuple(data["extent"][s].tolist()), int(data["seeds"][s]))
        for s in range(boxes.shape[0])
    ]
