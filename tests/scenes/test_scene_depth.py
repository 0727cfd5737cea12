"""Ray-cast depth (``geometry.render_depth``) against analytic depth in a box room."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.scenes import geometry
from legnav_jax.scenes.types import WALL_HEIGHT

WIDTH, HEIGHT = 64, 48
T = 0.1  # wall thickness, m


def _room(size):
    """Walls of a square room whose free interior is [T, size - T]^2 (overlapping corners)."""
    return np.asarray(
        [(0, 0, size, T), (0, size - T, size, size), (0, 0, T, size), (size - T, 0, size, size)],
        np.float32,
    )


@pytest.fixture(scope="module")
def render(spot):
    fn = jax.jit(
        functools.partial(geometry.render_depth, camera=spot.camera, width=WIDTH, height=HEIGHT)
    )
    return lambda boxes, pose: np.asarray(fn(jnp.asarray(boxes), jnp.asarray(pose, jnp.float32)))


def _pixel_tangents(hfov_deg):
    """Tangents of the pixel centres' azimuth (right positive) and elevation (up positive)
    from the pinhole model: focal length (W / 2) / tan(hfov / 2) pixels, square pixels."""
    focal = 0.5 * WIDTH / np.tan(np.deg2rad(hfov_deg) / 2)
    cols = (np.arange(WIDTH) + 0.5 - WIDTH / 2) / focal
    rows = (HEIGHT / 2 - np.arange(HEIGHT) - 0.5) / focal
    return cols, rows


def _analytic(size, pose, camera):
    """Metric z-buffer depth [H, W] in the room: walls are the exit of the interior square
    along each column's ray, times cos(azimuth); floor and ceiling planes per row."""
    x = pose[0] + camera.forward * np.cos(pose[2])
    y = pose[1] + camera.forward * np.sin(pose[2])
    tan_c, tan_r = _pixel_tangents(camera.hfov_deg)
    alpha = np.arctan(tan_c)
    phi = pose[2] - alpha  # image right is clockwise
    lo, hi = T, size - T
    with np.errstate(divide="ignore"):
        rx = np.where(np.cos(phi) > 0, (hi - x) / np.cos(phi), (lo - x) / np.cos(phi))
        ry = np.where(np.sin(phi) > 0, (hi - y) / np.sin(phi), (lo - y) / np.sin(phi))
    wall = np.minimum(np.abs(rx), np.abs(ry)) * np.cos(alpha)
    floor = camera.height / np.maximum(-tan_r, 1e-12)
    ceiling = (WALL_HEIGHT - camera.height) / np.maximum(tan_r, 1e-12)
    plane = np.where(tan_r < 0, floor, ceiling)
    return np.minimum(wall[None, :], plane[:, None])


def _normalise(depth, camera):
    d = np.clip(depth, camera.min_depth, camera.max_depth)
    return (d - camera.min_depth) / (camera.max_depth - camera.min_depth)


def test_facing_a_wall_square_on(render, spot):
    # Camera at x = 2 + 0.55 facing the wall at x = 5.9: planar depth 3.35 m in every column.
    pose = (2.0, 3.0, 0.0)
    img = render(_room(6.0), pose)
    cam = spot.camera
    middle = img[HEIGHT // 2 - 1]  # just above the horizon: the wall is nearer than the ceiling
    np.testing.assert_allclose(middle, _normalise(np.full(WIDTH, 3.35), cam), atol=1e-5)


@pytest.mark.parametrize(
    "pose",
    [(3.0, 3.0, 0.0), (2.0, 4.0, np.pi / 6), (4.5, 1.5, -1.75), (1.2, 1.2, np.pi), (3.3, 5.0, 2.2)],
)
def test_box_room_matches_analytic(render, spot, pose):
    size = 6.0
    img = render(_room(size), pose)
    want = _normalise(_analytic(size, pose, spot.camera), spot.camera)
    assert img.shape == (HEIGHT, WIDTH) and img.dtype == np.float32
    np.testing.assert_allclose(img, want, atol=2e-5)


def test_floor_rows_and_far_clip(render, spot):
    cam = spot.camera
    # In a 12.8 m room looking along the long diagonal the bottom rows see the floor.
    img = render(_room(12.8), (0.5, 0.5, np.pi / 4))
    _, tan_r = _pixel_tangents(cam.hfov_deg)
    bottom = HEIGHT - 1
    floor = cam.height / -tan_r[bottom]  # camera_height / tan(angle below the horizon)
    assert 0.3 < floor < 2.0
    np.testing.assert_allclose(img[bottom], _normalise(floor, cam), atol=1e-5)
    # Walls beyond max_depth (10 m) are clipped to 1 near the horizon's middle columns.
    horizon = img[HEIGHT // 2 - 1, WIDTH // 2 - 2 : WIDTH // 2 + 2]
    np.testing.assert_allclose(horizon, 1.0, atol=1e-6)
