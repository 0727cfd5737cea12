"""The package's import structure: DESIGN.md's floors hold and no module imports itself
back through others.

Every ``import`` of a ``legnav_jax`` module is read from the source (module level and
inside functions alike, since a lazy import is still a dependency). A module may import
modules of its own package and of lower floors only; two packages on one floor never
import each other. The README's module table lists the same floors.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "legnav_jax"

FLOORS = {
    # Facts, formats and helpers that import nothing of ours.
    "robots": 0,
    "velocity_log": 0,
    "logging": 0,
    "parallel": 0,
    # Models of the world: MJCF models, scenes, actuation.
    "robot_model": 1,
    "scenes": 1,
    "actuation": 1,
    # Low-level controllers.
    "control": 2,
    # Simulators: the kinematic and MJX backends, wrappers, the toy env.
    "envs": 3,
    # Tasks over the simulators, and learners over any environment: neither knows the other.
    "tasks": 4,
    "agents": 4,
    # What uses learners and tasks together: planners; the analysis of measured data.
    "planners": 5,
    "discrepancy": 5,
    # The safety advisor: trained on MJX rollouts, wraps PointNav policies and planners.
    "safety": 6,
    # Command lines.
    "train": 6,
    "tracking": 6,
    "episode_plot": 6,
    "eval": 7,
    "video": 7,
    "rma": 8,
    "render": 8,
    "study": 8,
    "bench": 9,
}
"""Floor of every top-level module or package of ``legnav_jax`` (higher imports lower)."""


def _modules() -> dict[str, Path]:
    found = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The legnav_jax modules that module ``name`` imports (resolved to known modules)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    targets = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            for alias in node.names:
                # ``from pkg import sub`` depends on the submodule; ``from mod import x`` on mod.
                sub = f"{base}.{alias.name}"
                targets.add(sub if sub in MODULES else base)
    resolved = set()
    for target in targets:
        while target and target not in MODULES:
            target = target.rpartition(".")[0]
        if target.startswith("legnav_jax.") and target != name:
            resolved.add(target)
    return resolved


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _top(name: str) -> str:
    return name.split(".")[1]


def test_every_top_level_module_has_a_floor():
    tops = {_top(name) for name in MODULES if name != "legnav_jax"}
    assert tops == set(FLOORS), f"floors missing for {tops - set(FLOORS)}"


def test_lower_floors_never_import_higher_ones():
    wrong = []
    for name, targets in GRAPH.items():
        if name == "legnav_jax":
            continue
        for target in targets:
            own, other = _top(name), _top(target)
            if own != other and FLOORS[other] >= FLOORS[own]:
                wrong.append(f"{name} (floor {FLOORS[own]}) imports {target} ({FLOORS[other]})")
    assert not wrong, "\n".join(sorted(wrong))


def test_no_module_imports_itself_back():
    cycles = []
    for start in GRAPH:
        stack, seen = [(start, (start,))], set()
        while stack:
            node, path = stack.pop()
            for target in GRAPH.get(node, ()):
                if target == start:
                    cycles.append(" -> ".join((*path, start)))
                elif target not in seen:
                    seen.add(target)
                    stack.append((target, (*path, target)))
    assert not cycles, "\n".join(sorted(set(cycles)))


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [
        # Loading an actuation model never pulls in the analysis (or SciPy's fitting).
        ("legnav_jax.actuation.registry", "legnav_jax.discrepancy"),
        # PPO takes its network and environment from outside.
        ("legnav_jax.agents.ppo", "legnav_jax.tasks"),
        ("legnav_jax.agents.ppo", "legnav_jax.agents.networks"),
        # The rollout takes a policy function, not PPO's config.
        ("legnav_jax.agents.rollout", "legnav_jax.agents.ppo"),
    ],
)
def test_the_seams_of_issue_63_stay_cut(module, forbidden):
    reached, stack = set(), [module]
    while stack:
        for target in GRAPH[stack.pop()]:
            if target not in reached:
                reached.add(target)
                stack.append(target)
    assert not any(r == forbidden or r.startswith(forbidden + ".") for r in reached), (
        f"{module} reaches {forbidden}"
    )
