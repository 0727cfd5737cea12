"""``mjx.step`` with a line search that stops once the whole batch has converged.

MJX's constraint solver runs its line search as a ``lax.scan`` of ``opt.ls_iterations``
steps, the steps after convergence being no-ops behind a ``lax.cond`` (so that
reverse-mode autodiff works through it). Under ``vmap`` that ``cond`` becomes a select:
every robot of a batch pays all ``ls_iterations`` steps at every solver iteration,
converged or not. A ``lax.while_loop`` with the same condition computes the same steps on
the same values (the states are bitwise equal: ``tests/test_mjx_linesearch.py``) and
stops when the last robot of the batch has converged, at the cost of a check per step
and of reverse-mode autodiff, which nothing here takes through the simulator.

Which is faster depends on the budget. MuJoCo's default of 50 line-search steps (the
lab's A1 of ``../shared/external_robots``, and most robot files a user brings) is the
case the early exit is for: a Raibert walk of that A1 among walls, 2 robots, ran 2.9x
faster on a 2-core CPU (4.17 -> 1.44 s for 2 navigation steps; ``python -m
legnav_jax.bench dynamic --robots a1 --batch-sizes 2 --measured-model ...
--no-self-collisions --linesearch scan,early_exit``,
``experiments/results/bench_dynamic_a1_external_linesearch_cpu.json``); the lab's Spot
only 1.2x (21.96 -> 18.11 s, ``bench_dynamic_spot_external_linesearch_cpu.json``:
most of its time goes elsewhere). With the
project's budget of 6 the two are within this CPU's noise (16 robots: 1.76 against
1.41 s in one run, 1.25-1.28 against 1.38-1.42 s in others), and on a GPU XLA reads a
while loop's condition back to the host at every step, which a scan of known length
need not (not measured here): ``auto`` keeps MJX's scan up to :data:`EARLY_EXIT_ABOVE`
steps.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import jax
import jax.numpy as jnp
from mujoco import mjx
from mujoco.mjx._src import solver as mjx_solver

LINESEARCHES = ("auto", "scan", "early_exit")
"""``scan``: MJX's own; ``early_exit``: the while loop; ``auto``: by the model's budget."""

EARLY_EXIT_ABOVE = 10
"""``auto`` exits early when the model allows more line-search steps than this (between
the project's 6, where the scan is faster, and MuJoCo's default 50, where it is not)."""

_LIBRARY_LOOP = "_while_loop_scan"
"""The function of ``mujoco.mjx._src.solver`` that runs MJX's line-search loop."""


def _while_loop(cond_fun, body_fun, init_val, max_iter: int):
    """``body_fun`` applied while ``cond_fun`` holds, at most ``max_iter`` times: what
    MJX's scan computes, without its steps after convergence."""

    def cond(carry):
        value, count = carry
        return cond_fun(value) & (count < max_iter)

    def body(carry):
        value, count = carry
        return body_fun(value), count + 1

    return jax.lax.while_loop(cond, body, (init_val, jnp.int32(0)))[0]


def supported() -> bool:
    """Whether the installed MJX runs its line search through the loop replaced here."""
    return callable(getattr(mjx_solver, _LIBRARY_LOOP, None))


def resolve(linesearch: str, ls_iterations: int) -> str:
    """``scan`` or ``early_exit`` for a model allowing ``ls_iterations`` steps.

    Raises:
      ValueError: an unknown name, or ``early_exit`` on an MJX without the loop.
    """
    if linesearch not in LINESEARCHES:
        raise ValueError(f"linesearch must be one of {LINESEARCHES}, got {linesearch!r}")
    if linesearch == "auto":
        early = ls_iterations > EARLY_EXIT_ABOVE and supported()
        return "early_exit" if early else "scan"
    if linesearch == "early_exit" and not supported():
        raise ValueError(
            f"this MJX has no mujoco.mjx._src.solver.{_LIBRARY_LOOP} to replace: use "
            "linesearch 'scan' (or 'auto')"
        )
    return linesearch


@contextlib.contextmanager
def _early_exit() -> Iterator[None]:
    """MJX's line search runs as :func:`_while_loop` while this is open (at trace time)."""
    library = getattr(mjx_solver, _LIBRARY_LOOP)
    setattr(mjx_solver, _LIBRARY_LOOP, _while_loop)
    try:
        yield
    finally:
        setattr(mjx_solver, _LIBRARY_LOOP, library)


def step(model: mjx.Model, data: mjx.Data, linesearch: str = "auto") -> Any:
    """``mjx.step(model, data)`` with the line search ``linesearch`` names
    (:data:`LINESEARCHES`; ``model.opt.ls_iterations`` is static, so ``auto`` is decided
    while tracing)."""
    if resolve(linesearch, int(model.opt.ls_iterations)) == "scan":
        return mjx.step(model, data)
    with _early_exit():
        return mjx.step(model, data)
