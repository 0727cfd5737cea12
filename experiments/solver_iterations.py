"""How many constraint-solver iterations a batch of MJX robots pays per physics step.

``python experiments/solver_iterations.py [--robot a1] [--batch-size 32] [--nav-steps 2]
[--measured-model PATH.xml] [--out FILE.json]``

MJX's solver is a ``lax.while_loop`` that stops when an environment has converged. Under
``vmap`` the loop runs until the last environment of the batch has converged, so every
environment pays the batch's largest iteration count at every physics step. This
diagnostic runs ``bench dynamic``'s rollout (random commands among the val split's
walls, Raibert) once, records every environment's iteration count at every physics step
and reports the mean count against the mean of the per-step batch maximum: their ratio is
what the batch costs over the environments' own needs (line-search steps come on top).

It records through a host callback placed, while MJX's solver is traced, after its
``while_loop``: for a diagnostic only (each physics step stops for the host), never
timed.
"""

from __future__ import annotations

import argparse
import json
import sys
import types
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import jax
import numpy as np
from mujoco.mjx._src import solver

from legnav_jax.bench import dynamic as bench_dynamic
from legnav_jax.envs import dynamic


@contextmanager
def counting(records: list[np.ndarray]) -> Iterator[None]:
    """While active, programs traced with MJX's solver append each environment's
    iteration count of each solve to ``records`` (in call order)."""

    def record(niter: np.ndarray) -> None:
        records.append(np.asarray(niter).reshape(-1).copy())

    class Lax:
        def __getattr__(self, name: str):
            return getattr(jax.lax, name)

        @staticmethod
        def while_loop(cond, body, init):
            out = jax.lax.while_loop(cond, body, init)
            if hasattr(out, "solver_niter"):
                jax.debug.callback(record, out.solver_niter, ordered=True)
            return out

    class Jax(types.ModuleType):
        def __getattr__(self, name: str):
            return getattr(jax, name)

    proxy = Jax("jax")
    proxy.lax = Lax()
    original = solver.jax
    solver.jax = proxy
    try:
        yield
    finally:
        solver.jax = original


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", default="a1")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--nav-steps", type=int, default=2)
    parser.add_argument("--measured-model", help="a user's MJCF (run without self-collisions)")
    parser.add_argument("--out", help="write the result here as JSON")
    args = parser.parse_args(argv)
    config = dynamic.DynamicConfig(
        model_file=args.measured_model, self_collisions=args.measured_model is None
    )
    records: list[np.ndarray] = []
    with counting(records):
        row = bench_dynamic.measure(
            args.robot, "raibert", args.batch_size, args.nav_steps, "val", config
        )
    # measure() runs the rollout more than once (compile, timing); the calls come in
    # order, one environment after another within a solve, so whole runs are kept.
    per_run = args.nav_steps * row["physics_steps_per_nav_step"] * args.batch_size
    counts = np.concatenate(records)
    if counts.size < per_run:
        raise SystemExit(f"recorded {counts.size} solves, fewer than one run ({per_run})")
    iters = counts[-per_run:].reshape(-1, args.batch_size)  # the last run: [steps, B]
    result = {
        "robot": args.robot,
        "model": row["model"],
        "batch_size": args.batch_size,
        "physics_steps": int(iters.shape[0]),
        "solver_iterations_cap": row["solver_iterations"],
        "ls_iterations": row["ls_iterations"],
        "mean_iterations": float(iters.mean()),
        "mean_batch_max_iterations": float(iters.max(1).mean()),
        "batch_cost_ratio": float(iters.max(1).mean() / iters.mean()),
        "p99_iterations": float(np.percentile(iters, 99)),
        "max_iterations": int(iters.max()),
        "steps_at_cap": float((iters.max(1) >= row["solver_iterations"]).mean()),
        "collided_fraction": row["collided_fraction"],
        "fell_fraction": row["fell_fraction"],
        "device": jax.devices()[0].device_kind,
    }
    print(json.dumps(result, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
