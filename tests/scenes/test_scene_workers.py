"""Scenes built on worker processes are the scenes built in the calling process."""

import jax
import numpy as np
import pytest

from legnav_jax.scenes import dataset, families, workers


def test_worker_processes_build_the_same_layouts_and_bank(spot):
    names = ["rooms", "maze", "pillars"]
    serial_layouts = families.mixture_split(names, "train", 4, workers=1)
    pooled_layouts = families.mixture_split(names, "train", 4, workers=2)
    for a, b in zip(serial_layouts, pooled_layouts, strict=True):
        assert a.seed == b.seed and a.extent == b.extent
        np.testing.assert_array_equal(a.boxes, b.boxes)
    serial = dataset.build_bank(serial_layouts, spot, 6, 3, episodes_per_goal=3, workers=1)
    pooled = dataset.build_bank(pooled_layouts, spot, 6, 3, episodes_per_goal=3, workers=2)
    leaves_a, leaves_b = jax.tree.leaves(serial), jax.tree.leaves(pooled)
    assert len(leaves_a) == len(leaves_b)
    for a, b in zip(leaves_a, leaves_b, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_worker_count_follows_the_environment(monkeypatch):
    monkeypatch.setenv(workers.WORKERS_ENV, "3")
    assert workers.default_workers(10) == 3
    monkeypatch.setenv(workers.WORKERS_ENV, "auto")
    cores = workers.available_cores()
    assert workers.default_workers(10_000) == max(1, cores - 1)
    assert workers.default_workers(workers.MIN_ITEMS_PER_WORKER - 1) == 1
    # pytest's __main__ is not one of the project's commands: no workers unless asked.
    monkeypatch.delenv(workers.WORKERS_ENV)
    assert workers.default_workers(10_000) == 1
    for bad in ("0", "-2", "many"):
        monkeypatch.setenv(workers.WORKERS_ENV, bad)
        with pytest.raises(ValueError, match="LEGNAV_WORKERS must be a positive integer"):
            workers.default_workers(10)
