"""Device mesh helpers for data-parallel training, on one host or several.

Training code never asks how many devices there are: it gets a :class:`jax.sharding.Mesh`
with one axis (:data:`AXIS`) over every device of every process, and
``shard_map`` splits the environments over it. On several hosts, call
:func:`initialize` first (the ``--distributed`` flag of the command lines); the same
code then spans all hosts.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np
from jax.sharding import Mesh

AXIS = "batch"
"""Name of the mesh axis the environments are split over."""


def initialize(distributed: bool) -> None:
    """Joins a multi-host run through ``jax.distributed.initialize()`` when asked.

    The coordinator address, process count and id come from the cluster environment
    (SLURM, Open MPI, Kubernetes or the JAX_COORDINATOR_ADDRESS family of variables).
    """
    if distributed:
        jax.distributed.initialize()


def make_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A one-axis mesh over ``devices`` (default: all devices of all processes)."""
    devices = list(jax.devices() if devices is None else devices)
    if not devices:
        raise ValueError("make_mesh needs at least one device")
    return Mesh(np.array(devices), (AXIS,))


def is_main_process() -> bool:
    """True on the process that logs and writes checkpoints."""
    return jax.process_index() == 0
