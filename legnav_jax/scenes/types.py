"""Scene and episode pytrees shared by every backend.

A scene's geometry is a fixed-size set of axis-aligned boxes extruded from the floor to
``WALL_HEIGHT``: the kinematic backend collides the footprint with them, the depth camera
ray-casts them, and the MJX backend places them as box geoms, so every simulator sees the
same world. Scenes with fewer boxes are padded with :data:`PAD_BOX`, which lies far
outside every scene and so never collides and is never seen.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

WALL_HEIGHT = 2.5  # m; obstacles and walls are extruded to this height, so is the ceiling
PAD_BOX = np.array([1.0e4, 1.0e4, 1.0e4 + 0.1, 1.0e4 + 0.1], np.float32)
"""(x_min, y_min, x_max, y_max) of a padding box, m: far beyond any scene and depth range."""


@struct.dataclass
class SceneBank:
    """All scenes of a split on device, with the geodesic fields of their goals.

    Attributes:
      boxes: [S, N, 4] float32, (x_min, y_min, x_max, y_max) in m, world frame; rows past a
        scene's real boxes are PAD_BOX.
      extent: [S, 2] float32, the scene's (width along x, depth along y), m; the scene lies
        in [0, extent] and the grid covers [0, grid_shape * resolution].
      geodesic: [G, H, W] float32, geodesic distance in m from each cell centre to goal g on
        the map inflated by the robot's footprint; ``UNREACHABLE`` where no path exists.
      field_scene: [G] int32, the scene each geodesic field belongs to.
      resolution: cell size of the geodesic grid, m (static).
      transparent: [S, N] bool, boxes that collide but cast no depth (glass panes,
        :mod:`legnav_jax.scenes.glass`); None: every box is seen.
    """

    boxes: jax.Array
    extent: jax.Array
    geodesic: jax.Array
    field_scene: jax.Array
    resolution: float = struct.field(pytree_node=False, default=0.05)
    transparent: jax.Array | None = None

    def seen_boxes(self, scene: jax.Array) -> jax.Array:
        """[N, 4] the boxes of scene ``scene`` that the depth camera sees: transparent
        ones replaced by :data:`PAD_BOX`."""
        boxes = self.boxes[scene]
        if self.transparent is None:
            return boxes
        return jnp.where(self.transparent[scene][:, None], jnp.asarray(PAD_BOX), boxes)

    @property
    def num_scenes(self) -> int:
        return self.boxes.shape[-3]

    @property
    def num_fields(self) -> int:
        return self.geodesic.shape[-3]


UNREACHABLE = 1.0e4
"""Geodesic distance stored for cells with no path to the goal (or inside obstacles), m."""


@struct.dataclass
class EpisodeSet:
    """PointNav episodes (Habitat style): start pose, goal and the start's geodesic distance.

    Attributes:
      scene: [E] int32, index into SceneBank.boxes.
      field: [E] int32, index into SceneBank.geodesic of this episode's goal field.
      start: [E, 3] float32, start pose (x, y, yaw); m, m, rad.
      goal: [E, 2] float32, goal position (x, y), m.
      start_geodesic: [E] float32, geodesic distance from start to goal, m.
    """

    scene: jax.Array
    field: jax.Array
    start: jax.Array
    goal: jax.Array
    start_geodesic: jax.Array

    @property
    def num_episodes(self) -> int:
        return self.scene.shape[-1]
