"""Checkpoints of a training run (orbax-checkpoint): train state plus run metadata.

A run directory holds ``checkpoints/<iteration>/`` folders, each with the full
:class:`~legnav_jax.agents.ppo.TrainState` (parameters, optimiser, observation
statistics, environment and recurrent state) and a JSON item with the robot, the run's
config and the iteration. Orbax writes each checkpoint into a temporary folder and
renames it when complete, so a crash never leaves a half-written checkpoint that looks
valid. The key of iteration i is derived from the run seed and i, so restoring the
state is enough to continue exactly.

:func:`export_policy` copies a run's policy alone (parameters and observation statistics,
a few MB) into a run directory of its own, which evaluates like the run but cannot resume
it: the way to move a trained policy off the machine that trained it.

    python -m legnav_jax.agents.checkpoint export RUN_DIR DEST_DIR [--iteration N]
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

FORMAT_VERSION = 3
"""Bumped when the checkpoint layout changes. 2: the LSTM layers hold one input kernel, one
recurrent kernel and one bias (was flax's per-gate cells). 3: the train state holds the
rollout's environments and the policy's carry as one ``actor`` field (was ``env_state``,
``core``, ``start``)."""

POLICY_FIELDS = ("params", "obs_stats")
"""The train-state fields that make up a policy: what evaluation restores and
:func:`export_policy` keeps."""

KEPT_FILES = ("noise_model.json",)
"""Files of a run directory that an exported policy keeps beside its checkpoint (the
fitted noise model a run was trained with, ``legnav_jax.train.NOISE_MODEL_COPY``)."""

POLICY_FORMATS = (2, 3)
"""Formats whose policy (parameters, observation statistics) :meth:`Checkpointer.
restore_subset` reads: the network and statistics layouts are the same in both, so older
runs still evaluate; resuming training needs :data:`FORMAT_VERSION`."""


def _empty(x: Any) -> bool:
    return hasattr(x, "shape") and 0 in tuple(x.shape)


def _fill_empty(tree: Any) -> Any:
    """``tree`` with every zero-size array replaced by a 1-element placeholder: orbax
    cannot write zero-size arrays, which simulator states hold (an MJX state without
    actuator activations has ``act`` of shape [B, 0])."""
    return jax.tree_util.tree_map(lambda x: np.zeros((1,), x.dtype) if _empty(x) else x, tree)


def _abstract_filled(target: Any, default: Any = None) -> Any:
    """The abstract arrays orbax restores into: ``target``'s, placeholders for its
    zero-size arrays (on ``default``'s sharding, or the first local device)."""
    device = default or jax.sharding.SingleDeviceSharding(jax.local_devices()[0])

    def one(x: Any) -> jax.ShapeDtypeStruct:
        if _empty(x):
            return jax.ShapeDtypeStruct((1,), x.dtype, sharding=device)
        sharding = getattr(x, "sharding", None) or device
        return jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=sharding)

    return jax.tree_util.tree_map(one, target)


def _unfill_empty(restored: Any, target: Any) -> Any:
    """``restored`` with ``target``'s zero-size arrays back in their placeholders' places."""
    return jax.tree_util.tree_map(
        lambda r, t: jnp.zeros(t.shape, t.dtype) if _empty(t) else r, restored, target
    )


class Checkpointer:
    """Saves and restores a run's checkpoints under ``run_dir / "checkpoints"``.

    Args:
      run_dir: the run directory.
      max_to_keep: most recent checkpoints kept on disk.
    """

    def __init__(self, run_dir: str | Path, max_to_keep: int = 3):
        self.directory = Path(run_dir).resolve() / "checkpoints"
        options = ocp.CheckpointManagerOptions(
            max_to_keep=max_to_keep, create=True, enable_async_checkpointing=False
        )
        self._manager = ocp.CheckpointManager(
            self.directory, options=options, item_names=("state", "meta")
        )

    def latest(self) -> int | None:
        """Iteration of the newest complete checkpoint, or None."""
        return self._manager.latest_step()

    def save(self, iteration: int, state: Any, meta: dict[str, Any]) -> None:
        """Writes the state and metadata of ``iteration`` (blocking until complete)."""
        meta = {**meta, "format": FORMAT_VERSION, "iteration": int(iteration)}
        self._manager.save(
            int(iteration),
            args=ocp.args.Composite(
                state=ocp.args.PyTreeSave(_fill_empty(state)), meta=ocp.args.JsonSave(meta)
            ),
            force=True,
        )
        self._manager.wait_until_finished()

    def read_meta(
        self, iteration: int | None = None, formats: tuple[int, ...] = POLICY_FORMATS
    ) -> dict[str, Any]:
        """The metadata of a checkpoint (default the newest).

        Args:
          iteration: which checkpoint; default the newest.
          formats: the formats accepted.

        Raises:
          ValueError: there is no checkpoint, it is not one of ours, or its format is not
            one of ``formats``.
        """
        iteration = self._require(iteration)
        try:
            restored = self._manager.restore(
                iteration, args=ocp.args.Composite(meta=ocp.args.JsonRestore())
            )
        except (FileNotFoundError, ValueError, KeyError) as e:
            raise ValueError(
                f"{self.directory / str(iteration)} is not a legnav_jax checkpoint "
                f"(no readable metadata: {e})"
            ) from e
        meta = dict(restored["meta"])
        if meta.get("format") not in formats:
            readable = " or ".join(map(str, formats))
            hint = (
                "; its policy still evaluates (python -m legnav_jax.eval), but training "
                "cannot resume it: start a new --run-dir"
                if meta.get("format") in POLICY_FORMATS
                else ""
            )
            raise ValueError(
                f"checkpoint {self.directory / str(iteration)} has format "
                f"{meta.get('format')!r}, this needs format {readable}{hint}"
            )
        return meta

    def restore(self, target: Any, iteration: int | None = None) -> tuple[Any, dict[str, Any]]:
        """Restores a checkpoint into the structure, shapes and shardings of ``target``.

        Args:
          target: a TrainState (arrays or ``jax.ShapeDtypeStruct`` with shardings) of the
            run being resumed, e.g. a freshly initialised one.
          iteration: which checkpoint; default the newest.

        Returns:
          (state, meta).

        Raises:
          ValueError: no checkpoint, or its arrays do not fit ``target``.
        """
        iteration = self._require(iteration)
        meta = self.read_meta(iteration, formats=(FORMAT_VERSION,))
        if meta.get("policy_only"):
            raise ValueError(
                f"checkpoint {self.directory / str(iteration)} holds an exported policy "
                f"({', '.join(POLICY_FIELDS)}) without the training state: it evaluates "
                "(python -m legnav_jax.eval) but cannot be resumed; resume the run it was "
                "exported from, or start a new --run-dir"
            )
        abstract = _abstract_filled(jax.tree_util.tree_map(ocp.utils.to_shape_dtype_struct, target))
        args = ocp.args.PyTreeRestore(
            abstract, restore_args=ocp.checkpoint_utils.construct_restore_args(abstract)
        )
        try:
            restored = self._manager.restore(iteration, args=ocp.args.Composite(state=args))
        except (ValueError, KeyError, TypeError, FileNotFoundError) as e:
            raise ValueError(
                f"checkpoint {self.directory / str(iteration)} is unreadable or does not fit "
                f"this run's train state (different network, env or num_envs?): {e}"
            ) from e
        return _unfill_empty(restored["state"], target), meta

    def restore_subset(
        self, target: dict[str, Any], iteration: int | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Restores only some fields of the saved train state (e.g. params, obs_stats).

        Evaluation uses this: it needs the policy but not the training environments'
        state, which may not even have the same structure in another simulator.

        Args:
          target: field name -> pytree of arrays or ``jax.ShapeDtypeStruct`` (placed on
            the first local device when they carry no sharding).
          iteration: which checkpoint; default the newest.

        Returns:
          ({field: restored pytree}, meta).
        """
        iteration = self._require(iteration)
        meta = self.read_meta(iteration)
        abstract = _abstract_filled(target)
        args = ocp.args.PyTreeRestore(
            abstract,
            restore_args=ocp.checkpoint_utils.construct_restore_args(abstract),
            partial_restore=True,
        )
        try:
            restored = self._manager.restore(iteration, args=ocp.args.Composite(state=args))
        except (ValueError, KeyError, TypeError, FileNotFoundError) as e:
            raise ValueError(
                f"checkpoint {self.directory / str(iteration)} is unreadable or its "
                f"{', '.join(target)} do not fit this network: {e}"
            ) from e
        return _unfill_empty(dict(restored["state"]), target), meta

    def close(self) -> None:
        self._manager.close()

    def _require(self, iteration: int | None) -> int:
        if iteration is None:
            iteration = self.latest()
        if iteration is None:
            raise ValueError(
                f"no checkpoint in {self.directory}; train first or pass the run directory "
                "that holds checkpoints/"
            )
        return iteration


def check_compatible(
    meta: dict[str, Any], robot: str, config: dict[str, Any], may_change: frozenset[str]
) -> None:
    """Refuses to continue a checkpoint of another robot or an incompatible config.

    Args:
      meta: the checkpoint's metadata (``robot`` and ``config``).
      robot: the robot of the run being resumed.
      config: the run's config as a JSON-like dict (nested dicts allowed).
      may_change: config keys allowed to differ: top-level (``total_steps``, with
        everything below it) or dotted paths (``ppo.update_unroll``).

    Raises:
      ValueError: naming the differing values, the checkpoint's and the run's.
    """
    if meta.get("robot") != robot:
        raise ValueError(
            f"checkpoint was trained for robot {meta.get('robot')!r} but this run is for "
            f"robot {robot!r}; pass --robot {meta.get('robot')} or a different --run-dir"
        )
    saved = meta.get("config", {})
    differences = [
        f"{path}: checkpoint {a!r}, this run {b!r}"
        for path, a, b in _diff(saved, config, "")
        if not any(path == key or path.startswith(key + ".") for key in may_change)
    ]
    if differences:
        raise ValueError(
            "checkpoint config is incompatible with this run; differing values: "
            + "; ".join(differences)
            + ". Resume with the checkpoint's settings or start a new --run-dir."
        )


def _diff(a: Any, b: Any, prefix: str):
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            path = f"{prefix}.{key}" if prefix else key
            yield from _diff(a.get(key), b.get(key), path)
    elif a != b:
        yield prefix, a, b


def _read_policy(
    run_dir: str | Path, iteration: int | None
) -> tuple[int, dict[str, Any], dict[str, Any]]:
    """(iteration, {field: host arrays} of :data:`POLICY_FIELDS`, meta) of one of
    ``run_dir``'s checkpoints (default the newest), read onto the CPU whatever the
    structure of the network (taken from the checkpoint itself)."""
    source = Checkpointer(run_dir)
    try:
        iteration = source._require(iteration)
        saved = ocp.PyTreeCheckpointHandler().metadata(source.directory / str(iteration) / "state")
        saved = getattr(saved, "tree", saved)  # the saved tree: shapes and dtypes
        missing = [f for f in POLICY_FIELDS if f not in saved]
        if missing:
            raise ValueError(f"checkpoint {source.directory / str(iteration)} has no {missing}")
        cpu = jax.sharding.SingleDeviceSharding(jax.devices("cpu")[0])
        abstract = jax.tree_util.tree_map(
            lambda m: jax.ShapeDtypeStruct(tuple(m.shape), m.dtype, sharding=cpu),
            {f: saved[f] for f in POLICY_FIELDS},
        )
        policy, meta = source.restore_subset(abstract, iteration)
    finally:
        source.close()
    return iteration, policy, meta


def policy_digest(run_dir: str | Path, iteration: int | None = None) -> str:
    """The SHA-256 (hex) of one of ``run_dir``'s policies (default the newest checkpoint):
    of every leaf of :data:`POLICY_FIELDS`, its path, dtype, shape and bytes, in tree order.

    Two checkpoints share a digest exactly when their policies act alike, bit for bit; a
    study that trains a lost checkpoint again compares digests to learn whether the
    evaluations it already holds were of this policy.
    """
    _, policy, _ = _read_policy(run_dir, iteration)
    digest = hashlib.sha256()
    for path, leaf in jax.tree_util.tree_flatten_with_path(policy)[0]:
        value = np.ascontiguousarray(np.asarray(leaf))
        digest.update(f"{jax.tree_util.keystr(path)}|{value.dtype}|{value.shape}|".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()


def export_policy(run_dir: str | Path, dest: str | Path, iteration: int | None = None) -> Path:
    """Writes the policy of one of ``run_dir``'s checkpoints into a new run directory.

    The new directory holds one checkpoint of the same iteration with only
    :data:`POLICY_FIELDS` of the train state and the same metadata (marked
    ``policy_only``), and the :data:`KEPT_FILES` the run has. Evaluation reads it like
    the run; resuming it is refused.

    Args:
      run_dir: the run directory (holds ``checkpoints/``).
      dest: the new run directory; it must not hold a checkpoint yet.
      iteration: which checkpoint; default the newest.

    Returns:
      ``dest``'s checkpoint folder.

    Raises:
      ValueError: no checkpoint in ``run_dir``, or ``dest`` already holds one.
    """
    iteration, policy, meta = _read_policy(run_dir, iteration)
    target = Checkpointer(dest, max_to_keep=1)
    try:
        if target.latest() is not None:
            raise ValueError(
                f"{target.directory} already holds a checkpoint (iteration "
                f"{target.latest()}); export into an empty directory"
            )
        target.save(iteration, policy, {**meta, "policy_only": True})
    finally:
        target.close()
    for name in KEPT_FILES:
        if (Path(run_dir) / name).exists():
            shutil.copyfile(Path(run_dir) / name, Path(dest) / name)
    return target.directory / str(iteration)


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m legnav_jax.agents.checkpoint",
        description="Copy a run's policy alone into a run directory of its own.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="the policy of a run's checkpoint, without its state")
    e.add_argument("run_dir", help="the run directory (holds checkpoints/)")
    e.add_argument("dest", help="the new run directory (must hold no checkpoint)")
    e.add_argument("--iteration", type=int, help="which checkpoint (default the newest)")
    args = p.parse_args(argv)
    written = export_policy(args.run_dir, args.dest, args.iteration)
    size = sum(f.stat().st_size for f in written.rglob("*") if f.is_file())
    print(f"wrote {written} ({size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
