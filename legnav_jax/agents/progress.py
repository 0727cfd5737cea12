"""An evaluation's progress on disk, so that one too long for a single sitting resumes.

An evaluation in a slow simulator (a user's MJCF at MuJoCo's 100 solver iterations, a
326-step A1 episode) can outlast the time a machine is held. :func:`save` writes where it
stands (the seed being run, its step, the :class:`~legnav_jax.agents.acting.EvalCarry`
and the finished seeds' per-episode results) into one compressed ``.npz`` (about 19 kB per
environment: 4 MJX environments of the lab's A1 took 74 kB), and :func:`load` reads it back
into the structure of a fresh carry. Since step t's keys depend only on the evaluation's
key and t (:func:`~legnav_jax.agents.acting.advance`), a resumed evaluation ends exactly
as one run at once.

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

FORMAT = 1
"""Bumped when the file's layout changes."""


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


def save(path: str | Path, fingerprint: dict[str, Any], progress: Progress) -> Path:
    """Writes ``progress`` to ``path`` (atomically: a crash leaves the previous file)."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    for i, leaf in enumerate(jax.tree_util.tree_leaves(progress.carry)):
        arrays[f"carry_{i}"] = np.asarray(jax.random.key_data(leaf) if _is_key(leaf) else leaf)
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
    if header.get("format") != FORMAT:
        raise ValueError(f"{path} has progress format {header.get('format')!r}, not {FORMAT}")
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
    leaves, treedef = jax.tree_util.tree_flatten(like)
    if sum(1 for name in arrays if name.startswith("carry_")) != len(leaves):
        raise ValueError(f"{path}'s carry does not fit this evaluation; delete it")
    restored = []
    for i, leaf in enumerate(leaves):
        value = arrays[f"carry_{i}"]
        if _is_key(leaf):
            restored.append(jax.random.wrap_key_data(value))
            continue
        if value.shape != tuple(leaf.shape) or value.dtype != leaf.dtype:
            raise ValueError(
                f"{path}'s carry does not fit this evaluation (leaf {i}: {value.shape} "
                f"{value.dtype}, expected {tuple(leaf.shape)} {leaf.dtype}); delete it"
            )
        restored.append(value)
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
        carry=jax.tree_util.tree_unflatten(treedef, restored),
        results=results,
    )
