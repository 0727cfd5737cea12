"""Shared fixtures of the scene tests: a private geodesic cache, robots, small layouts."""

from __future__ import annotations

import os

import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.scenes import layout

WALL = 0.1
"""Wall thickness of the hand-made rooms, m."""


def _room(width: float, depth: float, inner=(), seed: int = 0) -> layout.Layout:
    """A [0, width] x [0, depth] room with WALL-thick outer walls plus ``inner`` boxes."""
    t = WALL
    walls = [
        (0.0, 0.0, width, t),
        (0.0, depth - t, width, depth),
        (0.0, t, t, depth - t),
        (width - t, t, width, depth - t),
    ]
    return layout.Layout(np.asarray(walls + list(inner), np.float32), (width, depth), seed)


@pytest.fixture(scope="session")
def make_room():
    """Factory of hand-made box rooms: ``make_room(width, depth, inner=(), seed=0)``."""
    return _room


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    """Points the geodesic cache at a temporary folder for the whole session."""
    previous = os.environ.get("LEGNAV_CACHE")
    path = tmp_path_factory.mktemp("legnav_cache")
    os.environ["LEGNAV_CACHE"] = str(path)
    yield path
    if previous is None:
        os.environ.pop("LEGNAV_CACHE", None)
    else:
        os.environ["LEGNAV_CACHE"] = previous


@pytest.fixture(scope="session")
def spot():
    return robots.load("spot")


@pytest.fixture(scope="session")
def a1():
    return robots.load("a1")


@pytest.fixture(scope="session")
def generated_layouts():
    """A dozen generated layouts, shared by the layout and episode tests."""
    return [layout.generate(seed) for seed in range(12)]
