"""Procedural indoor scenes: box geometry, occupancy grids, geodesic distance, depth."""

from legnav_jax.scenes.types import PAD_BOX, UNREACHABLE, WALL_HEIGHT, EpisodeSet, SceneBank

__all__ = ["PAD_BOX", "UNREACHABLE", "WALL_HEIGHT", "EpisodeSet", "SceneBank"]
