"""Named numerical settings of the MJX simulation: two implementations of one fidelity.

The transfer study (:mod:`legnav_jax.study.transfer`) measures how much a policy trained
in one dynamic simulator overfits to its quirks by evaluating it in another, as *Rethinking
Sim2Real* crosses Habitat and iGibson (its Table 3). Here the other simulator is the same
robot model integrated with other numerics: a physics step of half the length and three
times the constraint-solver and line-search iterations, so contacts are resolved more
stiffly and more exactly and a gait's foot impacts land on other steps. The controllers
keep their own rates (they tick every ``control_dt`` whatever the physics step).
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class PhysicsVariant:
    """How one implementation departs from the model's own numerics.

    Attributes:
      timestep_scale: the physics step is the one the backend would use (the model's, or
        the walking controller's ``physics_dt``) times this.
      solver_iterations: MJX constraint-solver iterations (None: the backend's).
      ls_iterations: line-search iterations (None: the backend's).
    """

    timestep_scale: float = 1.0
    solver_iterations: int | None = None
    ls_iterations: int | None = None

    def __post_init__(self):
        if not self.timestep_scale > 0:
            raise ValueError(f"timestep_scale must be > 0, got {self.timestep_scale}")


PHYSICS: dict[str, PhysicsVariant] = {
    "mjx": PhysicsVariant(),
    "mjx_fine": PhysicsVariant(timestep_scale=0.5, solver_iterations=12, ls_iterations=18),
}
"""Registered implementations of the dynamic backend: ``mjx`` (the model as written) and
``mjx_fine`` (0.5x timestep, 12 solver and 18 line-search iterations, three times the
model's 4 and 6)."""


def get(name: str) -> PhysicsVariant:
    """The variant ``name``.

    Raises:
      ValueError: an unregistered name (the message lists the known ones).
    """
    if name not in PHYSICS:
        raise ValueError(
            f"unknown physics {name!r}; use one of {', '.join(PHYSICS)} "
            "(register one in legnav_jax.envs.physics.PHYSICS)"
        )
    return PHYSICS[name]
