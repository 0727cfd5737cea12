"""Shared fixtures of the scene tests: a private geodesic cache, robots, small layouts."""

from __future__ import annotations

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


@pytest.fixture(scope="session")
def private_cache_dir(tmp_path_factory):
    """One temporary geodesic cache folder for every scene test of the session."""
    return tmp_path_factory.mktemp("legnav_cache")


@pytest.fixture(autouse=True)
def private_cache(private_cache_dir, monkeypatch):
    """Points the geodesic cache at :func:`private_cache_dir` during each scene test only,
    so the tests that run after them in the same worker keep the shared cache."""
    monkeypatch.setenv("LEGNAV_CACHE", str(private_cache_dir))
    return private_cache_dir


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
