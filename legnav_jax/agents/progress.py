"""An evaluation's progress on disk, so that one too long for a single sitting resumes.

An evaluation in a slow simulator (a user's MJCF at MuJoCo's 100 solver iterations, a
326-step A1 episode) can outlast the time a machine is held. :func:`save` writes where it
stands (the seed being run, its step, the :class:`~legnav_jax.agents.acting.EvalCarry`
and the finished seeds' per-episode results) into one compressed ``.npz``, and :func:`load`
reads it back into the structure of a fresh carry. Of an ``mjx.Data`` in the carry only
:data:`~legnav_jax.envs.mjx_robot.RESUME_FIELDS` are written (the state the next physics
step reads; it computes the rest afresh) and the rest comes back as zeros: a few hundred
bytes an environment instead of about 11 kB compressed for the lab's A1 among walls. Since
step t's keys depend only on the evaluation's key and t
(:func:`~legnav_jax.agents.acting.advance`), a resumed evaluation ends exactly as one run
at once.

A fingerprint (a JSON-able dict of whatever decides the results: checkpoints, simulator,
episodes, seeds) is stored with the progress; :func:`load` refuses progress written by
another evaluation.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np
from mujoco import mjx

from legnav_jax.envs.mjx_robot import RESUME_FIELDS

FORMAT = 2
"""Bumped when the file's layout changes. 2: an ``mjx.Data`` keeps only its
:data:`~legnav_jax.envs.mjx_robot.RESUME_FIELDS` (1: every field; still read)."""

READABLE_FORMATS = (1, 2)
"""Formats :func:`load` reads: a paused evaluation goes on across the change."""


@dataclass(frozen=True)
class Progress:
    """Where a paused evaluation stands.

    Attributes:
      seed: the seed being run when it paused.
      step: the steps of that seed taken.
      carry: the evaluation carry at that step (host arrays in the carry's structure).
      results: the finished seeds' results, ``results[k][seed][metric]`` -> [E] array for
        each of the K policies evaluated together.
    """

    seed: int
    step: int
    carry: Any
    results: list[list[dict[str, np.ndarray]]]


def _is_key(x: Any) -> bool:
    return jax.dtypes.issubdtype(getattr(x, "dtype", np.float32), jax.dtypes.prng_key)


def _is_data(x: Any) -> bool:
    return isinstance(x, mjx.Data)


def _kept_fields(data: mjx.Data) -> list[str]:
    return [f for f in RESUME_FIELDS if hasattr(data, f)]


def _saved_leaves(carry: Any) -> list[tuple[str, Any]]:
    """(name, leaf) of every leaf that is written: each leaf of ``carry``, and of an
    ``mjx.Data`` in it the leaves of its :data:`RESUME_FIELDS` only."""
    saved = []
    for i, node in enumerate(jax.tree_util.tree_leaves(carry, is_leaf=_is_data)):
        if not _is_data(node):
            saved.append((f"carry_{i}", node))
            continue
        for field in _kept_fields(node):
            for j, leaf in enumerate(jax.tree_util.tree_leaves(getattr(node, field))):
                saved.append((f"carry_{i}.{field}.{j}", leaf))
    return saved


def _rebuild(like: Any, restored: dict[str, Any]) -> Any:
    """``like``'s structure with the ``restored`` leaves (named as by
    :func:`_saved_leaves`); an ``mjx.Data``'s other fields are zeros."""
    nodes, treedef = jax.tree_util.tree_flatten(like, is_leaf=_is_data)
    rebuilt = []
    for i, node in enumerate(nodes):
        if not _is_data(node):
            rebuilt.append(restored[f"carry_{i}"])
            continue
        data = jax.tree_util.tree_map(lambda x: np.zeros(x.shape, x.dtype), node)
        for field in _kept_fields(node):
            leaves, field_def = jax.tree_util.tree_flatten(getattr(node, field))
            values = [restored[f"carry_{i}.{field}.{j}"] for j in range(len(leaves))]
            data = data.replace(**{field: jax.tree_util.tree_unflatten(field_def, values)})
        rebuilt.append(data)
    return jax.tree_util.tree_unflatten(treedef, rebuilt)


def save(path: str | Path, fingerprint: dict[str, Any], progress: Progress) -> Path:
    """Writes ``progress`` to ``path`` (atomically: a crash leaves the previous file)."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    for name, leaf in _saved_leaves(progress.carry):
        arrays[name] = np.asarray(jax.random.key_data(leaf) if _is_key(leaf) else leaf)
    names = sorted({n for policy in progress.results for seed in policy for n in seed})
    for k, policy in enumerate(progress.results):
        for s, seed in enumerate(policy):
            for name, value in seed.items():
                arrays[f"result_{k}_{s}_{name}"] = np.asarray(value)
    header = {
        "format": FORMAT,
        "fingerprint": fingerprint,
        "seed": int(progress.seed),
        "step": int(progress.step),
        "seeds_done": [len(p) for p in progress.results],
        "metrics": names,
    }
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)
    return path


def load(path: str | Path, fingerprint: dict[str, Any], like: Any) -> Progress:
    """Reads the progress at ``path`` into the structure of ``like``.

    Args:
      path: a file written by :func:`save`.
      fingerprint: this evaluation's; it must equal the stored one.
      like: a carry (arrays or ``jax.ShapeDtypeStruct``) of this evaluation's structure.

    Raises:
      ValueError: the file is not progress of this format, or of another evaluation, or
        its carry does not fit ``like``.
    """
    path = Path(path)
    try:
        with np.load(path) as data:
            arrays = {name: data[name] for name in data.files}
        header = json.loads(arrays.pop("header").tobytes().decode())
    except (OSError, ValueError, KeyError) as e:
        raise ValueError(f"{path} is not an evaluation's progress ({e}); delete it") from e
    if header.get("format") not in READABLE_FORMATS:
        raise ValueError(
            f"{path} has progress format {header.get('format')!r}, not one of "
            f"{READABLE_FORMATS}; delete it to start the evaluation afresh"
        )
    stored = header["fingerprint"]
    if stored != fingerprint:
        differ = sorted(
            k for k in set(stored) | set(fingerprint) if stored.get(k) != fingerprint.get(k)
        )
        raise ValueError(
            f"{path} holds the progress of another evaluation (it differs in "
            f"{', '.join(differ)}); run that evaluation's command again, or delete the file "
            "to start this one afresh"
        )
    if header["format"] == 1:  # every leaf, in order
        expected = [(f"carry_{i}", x) for i, x in enumerate(jax.tree_util.tree_leaves(like))]
    else:
        expected = _saved_leaves(like)
    if {name for name in arrays if name.startswith("carry_")} != {n for n, _ in expected}:
        raise ValueError(f"{path}'s carry does not fit this evaluation; delete it")
    restored = {}
    for name, leaf in expected:
        value = arrays[name]
        if _is_key(leaf):
            restored[name] = jax.random.wrap_key_data(value)
            continue
        if value.shape != tuple(leaf.shape) or value.dtype != leaf.dtype:
            raise ValueError(
                f"{path}'s carry does not fit this evaluation ({name}: {value.shape} "
                f"{value.dtype}, expected {tuple(leaf.shape)} {leaf.dtype}); delete it"
            )
        restored[name] = value
    results = [
        [
            {
                n: arrays[f"result_{k}_{s}_{n}"]
                for n in header["metrics"]
                if f"result_{k}_{s}_{n}" in arrays
            }
            for s in range(done)
        ]
        for k, done in enumerate(header["seeds_done"])
    ]
    return Progress(
        seed=header["seed"],
        step=header["step"],
        carry=(
            jax.tree_util.tree_unflatten(
                jax.tree_util.tree_structure(like), [restored[n] for n, _ in expected]
            )
            if header["format"] == 1
            else _rebuild(like, restored)
        ),
        results=results,
    )
