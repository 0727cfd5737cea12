"""Host work on many scenes (layouts, episodes, geodesic fields) spread over CPU processes.

Building thousands of training scenes is host work: generating a layout takes 5-60 ms and
sampling its episodes with their Dijkstra fields about 125 ms (cold cache, one core), so
2,000 scenes take minutes on one core. Each scene's result depends only on its own seed,
so :func:`map_scenes` runs them in a pool of ``spawn``-ed worker processes (a forked JAX
process can deadlock) whose JAX uses the CPU only, and returns results in input order:
the same scenes and episodes whatever the worker count.

The worker count is :func:`default_workers`: ``$LEGNAV_WORKERS`` when set (a count, or
``auto``); else, under the project's own commands (``python -m legnav_jax....``, whose
``__main__`` a spawned process may import again), one process per available core but
one, and none (the calling process) for fewer than :data:`MIN_ITEMS_PER_WORKER` items
per worker, where starting processes costs more than it saves. Elsewhere (a notebook, a
script) it is 1, since a spawned worker imports the caller's main module again, and a
script without an ``if __name__ == "__main__":`` guard would run once more in each:
set ``LEGNAV_WORKERS=auto`` there to use the cores.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any, TypeVar

T = TypeVar("T")

MIN_ITEMS_PER_WORKER = 32
"""A worker process is started only for at least this many items (starting one and
importing JAX in it takes a few seconds)."""
WORKERS_ENV = "LEGNAV_WORKERS"
"""Environment variable that fixes the worker count (``1``: no worker processes)."""


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS reports one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def default_workers(num_items: int) -> int:
    """Worker processes for ``num_items`` scenes (1: run them in the calling process).

    Raises:
      ValueError: ``$LEGNAV_WORKERS`` is set to something other than a positive integer.
    """
    text = os.environ.get(WORKERS_ENV, "").strip()
    if text and text != "auto":
        try:
            workers = int(text)
        except ValueError:
            workers = 0
        if workers < 1:
            raise ValueError(f"${WORKERS_ENV} must be a positive integer or 'auto', got {text!r}")
        return workers
    if not text and not _project_main():
        return 1
    return max(1, min(available_cores() - 1, num_items // MIN_ITEMS_PER_WORKER))


def _project_main() -> bool:
    """Whether this process runs one of the project's modules (``python -m
    legnav_jax....``), whose ``__main__`` spawned workers can import again safely."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    return spec is not None and spec.name.startswith("legnav_jax.")


def _cpu_only() -> None:
    """Worker initialiser: this process's JAX never touches an accelerator."""
    import jax

    jax.config.update("jax_platforms", "cpu")


def map_scenes(fn: Callable[[Any], T], items: Sequence[Any], workers: int | None = None) -> list[T]:
    """``[fn(item) for item in items]``, spread over ``workers`` CPU processes.

    Args:
      fn: a picklable function of one item (a module-level function or a
        ``functools.partial`` of one); it must be deterministic in its item.
      items: picklable inputs.
      workers: process count; None: :func:`default_workers`; 1: no worker processes.

    Returns:
      The results, in the order of ``items``.
    """
    count = default_workers(len(items)) if workers is None else workers
    if count < 1:
        raise ValueError(f"workers must be >= 1, got {count}")
    count = min(count, len(items))
    if count <= 1:
        return [fn(item) for item in items]
    chunk = max(1, len(items) // (4 * count))
    with ProcessPoolExecutor(count, mp_context=get_context("spawn"), initializer=_cpu_only) as pool:
        return list(pool.map(fn, items, chunksize=chunk))
