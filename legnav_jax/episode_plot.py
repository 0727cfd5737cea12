"""Seeing what a policy does: PointNav episodes traced and drawn top-down.

:func:`trace_episodes` runs fixed episodes as the evaluation does (the same resets and
keys, :func:`legnav_jax.agents.acting.trace`) and keeps every step's true pose and
collision; :func:`draw_episode` draws one on its scene: the boxes, the goal's geodesic
field, the geodesic shortest path, the robot's trajectory with its heading, the steps that
collided and where it fell. :func:`write_gallery` writes the worst episodes of an
evaluation as pictures (``eval --gallery N``); ``python -m legnav_jax.render`` draws the
episodes asked for.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax.agents import acting
from legnav_jax.agents.policy import Agent
from legnav_jax.scenes.types import KIND_CYLINDER, UNREACHABLE, as_rows, is_padding


@dataclasses.dataclass(frozen=True)
class EpisodeTrace:
    """What happened in one episode.

    Attributes:
      episode: its index in the env's episodes.
      poses: [K + 1, 3] true (x, y, yaw) at the start and after each of its K steps.
      collided: [K] bool, the step touched an obstacle.
      fell: whether it ended in a fall.
      metrics: its final metrics (success, spl, collisions, ...), floats.
    """

    episode: int
    poses: np.ndarray
    collided: np.ndarray
    fell: bool
    metrics: dict[str, float]


def record_step(state: Any) -> dict[str, jax.Array]:
    """What a trace keeps of each step's env state (for :func:`traces_from`)."""
    m = state.metrics
    return {
        "pose": state.obs.privileged.pose,
        "collisions": m.collisions,
        "fell": m.fell,
        "success": m.success,
        "spl": m.spl,
        "path_length": m.path_length,
        "episode_length": m.episode_length,
    }


def run_trace(
    env: Any,
    env_params: Any,
    agent: Agent,
    episodes: np.ndarray,
    record: Any,
    seed: int = 0,
    deterministic: bool = False,
) -> tuple[Any, np.ndarray]:
    """Runs ``episodes`` with ``agent`` as ``eval`` runs them with ``PRNGKey(seed)``
    (:func:`legnav_jax.agents.acting.trace`, one compiled program) and returns on the host
    ``record(state)`` of every step ([T + 1, E, ...] leaves) and the running mask
    ([T + 1, E])."""
    episodes = jnp.asarray(episodes, jnp.int32)

    @jax.jit
    def run(env_params, agent_params, key):
        act = agent.make_policy(env_params, agent_params)
        carry = agent.initial_carry(episodes.shape[0])
        return acting.trace(env, env_params, act, carry, episodes, key, record, deterministic)

    return jax.device_get(run(env_params, agent.params, jax.random.PRNGKey(seed)))


def trace_episodes(
    env: Any,
    env_params: Any,
    agent: Agent,
    episodes: np.ndarray,
    seed: int = 0,
    deterministic: bool = False,
) -> list[EpisodeTrace]:
    """Runs ``episodes`` of a PointNav env with ``agent`` (what ``eval`` runs with
    ``PRNGKey(seed)``) and returns each one's trace."""
    records, running = run_trace(env, env_params, agent, episodes, record_step, seed, deterministic)
    return traces_from(records, running, np.asarray(episodes))


def traces_from(records: Any, running: np.ndarray, episodes: np.ndarray) -> list[EpisodeTrace]:
    """Each episode's :class:`EpisodeTrace` from ``acting.trace``'s host records of
    :func:`record_step` ([T + 1, E, ...] leaves) and its running mask ([T + 1, E])."""
    traces = []
    for i, episode in enumerate(np.asarray(episodes)):
        steps = int(running[1:, i].sum())  # records after a step taken while running
        hits = np.diff(records["collisions"][: steps + 1, i]) > 0
        last = steps  # the record at the step that ended it
        traces.append(
            EpisodeTrace(
                episode=int(episode),
                poses=np.asarray(records["pose"][: steps + 1, i]),
                collided=hits,
                fell=bool(records["fell"][last, i] > 0),
                metrics={
                    k: float(records[k][last, i])
                    for k in ("success", "spl", "collisions", "path_length", "episode_length")
                },
            )
        )
    return traces


def geodesic_path(field: np.ndarray, resolution: float, start: np.ndarray) -> np.ndarray:
    """[K, 2] the shortest path from ``start`` ([2] m) down a geodesic field [H, W]
    (row: y, column: x, cell centres at (i + 0.5) res): steepest descent over the 8
    neighbours until the field stops falling (the goal's cell)."""
    h, w = field.shape
    cell = np.clip((np.asarray(start[:2]) / resolution).astype(int), 0, [w - 1, h - 1])
    col, row = int(cell[0]), int(cell[1])
    path = [(col, row)]
    for _ in range(h * w):
        best = (field[row, col], col, row)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                r, c = row + dr, col + dc
                if (dr or dc) and 0 <= r < h and 0 <= c < w and field[r, c] < best[0]:
                    best = (field[r, c], c, r)
        if best[1:] == (col, row) or best[0] >= UNREACHABLE:
            break
        col, row = best[1], best[2]
        path.append((col, row))
    return (np.asarray(path, np.float64) + 0.5) * resolution


def draw_obstacles(
    ax: Any, boxes: np.ndarray, transparent: np.ndarray | None = None, color: str = "0.35"
) -> None:
    """Draws obstacle rows ([N, 6] or [N, 4], :mod:`legnav_jax.scenes.types`) on a
    matplotlib axes: turned boxes as rectangles, cylinders as discs, glass panes
    (``transparent``, [N] bool) in light blue; padding rows are left out."""
    from matplotlib.patches import Circle, Rectangle

    rows = as_rows(np.asarray(boxes, np.float32))
    glass = np.zeros(len(rows), bool) if transparent is None else np.asarray(transparent)
    for row, pane, pad in zip(rows, glass, is_padding(rows), strict=True):
        if pad:
            continue
        style = {"color": "tab:cyan" if pane else color, "lw": 1.5 if pane else 0}
        (x0, y0, x1, y1), yaw = row[:4], float(row[4])
        if row[5] == KIND_CYLINDER:
            ax.add_patch(Circle((0.5 * (x0 + x1), 0.5 * (y0 + y1)), 0.5 * (x1 - x0), **style))
        else:
            centre = (0.5 * (x0 + x1), 0.5 * (y0 + y1))
            ax.add_patch(
                Rectangle(
                    (x0, y0),
                    x1 - x0,
                    y1 - y0,
                    angle=np.degrees(yaw),
                    rotation_point=centre,
                    **style,
                )
            )


def draw_episode(
    ax: Any,
    boxes: np.ndarray,
    extent: np.ndarray,
    field: np.ndarray,
    resolution: float,
    goal: np.ndarray,
    success_radius: float,
    trace: EpisodeTrace,
    title: str = "",
    transparent: np.ndarray | None = None,
) -> None:
    """Draws one episode on a matplotlib axes (see the module docstring); ``transparent``
    ([N] bool) marks the glass panes among ``boxes``, drawn in light blue."""
    from matplotlib.patches import Circle

    reachable = np.ma.masked_where(field >= UNREACHABLE, field)
    h, w = field.shape
    ax.imshow(
        reachable,
        origin="lower",
        extent=(0, w * resolution, 0, h * resolution),
        cmap="Blues_r",
        alpha=0.35,
    )
    draw_obstacles(ax, boxes, transparent)
    path = geodesic_path(field, resolution, trace.poses[0, :2])
    ax.plot(path[:, 0], path[:, 1], "--", color="tab:green", lw=1.2, label="geodesic path")
    xy = trace.poses[:, :2]
    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:orange", lw=1.5, label="robot")
    every = max(1, len(xy) // 25)
    yaw = trace.poses[::every, 2]
    ax.quiver(
        xy[::every, 0],
        xy[::every, 1],
        np.cos(yaw),
        np.sin(yaw),
        color="tab:orange",
        scale=30,
        width=0.004,
    )
    hit = xy[1:][trace.collided]
    if len(hit):
        ax.plot(hit[:, 0], hit[:, 1], "x", color="tab:red", ms=6, label="collision")
    if trace.fell:
        ax.plot(*xy[-1], "v", color="black", ms=9, label="fell")
    ax.plot(*xy[0], "o", color="tab:green", ms=7, label="start")
    ax.add_patch(Circle(goal, success_radius, fill=False, color="tab:purple", lw=1.5))
    ax.plot(*goal, "*", color="tab:purple", ms=12, label="goal")
    ax.set_xlim(0, float(extent[0]))
    ax.set_ylim(0, float(extent[1]))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    m = trace.metrics
    ax.set_title(
        title
        or f"episode {trace.episode}: success {m['success']:.0f}, SPL {m['spl']:.2f}, "
        f"{m['episode_length']:.0f} steps, {m['collisions']:.0f} collisions",
        fontsize=9,
    )
    ax.legend(loc="upper right", fontsize=7)


def write_pictures(env: Any, env_params: Any, traces: list[EpisodeTrace], out: Path) -> list[Path]:
    """Writes ``episode_<k>.png`` per trace into ``out``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes, eps = env_params.scenes, env_params.episodes
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for trace in traces:
        k = trace.episode
        scene, field = int(eps.scene[k]), int(eps.field[k])
        extent = np.asarray(scenes.extent[scene])
        fig, ax = plt.subplots(figsize=(6, 6 * min(2.0, max(0.5, extent[1] / extent[0]))))
        draw_episode(
            ax,
            np.asarray(scenes.boxes[scene]),
            extent,
            np.asarray(scenes.geodesic[field]),
            scenes.resolution,
            np.asarray(eps.goal[k]),
            env.robot.nav.success_radius,
            trace,
            transparent=None
            if scenes.transparent is None
            else np.asarray(scenes.transparent[scene]),
        )
        fig.tight_layout()
        path = out / f"episode_{k}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def worst_episodes(metrics: dict[str, np.ndarray], episodes: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` worst of ``episodes`` by their metrics ([E] each): failures first,
    then by SPL, then by collisions (most first)."""
    order = np.lexsort(
        (
            -np.asarray(metrics["collisions"]),
            np.asarray(metrics["spl"]),
            np.asarray(metrics["success"]),
        )
    )
    return np.asarray(episodes)[order[: max(0, min(count, len(order)))]]


def write_gallery(
    env: Any,
    env_params: Any,
    agent: Agent,
    metrics: dict[str, np.ndarray],
    episodes: np.ndarray,
    count: int,
    out: Path,
    seed: int = 0,
    deterministic: bool = False,
) -> list[Path]:
    """The ``count`` worst episodes of an evaluation (``metrics`` of its seed ``seed``
    over ``episodes``) traced again and drawn into ``out``."""
    if count < 1:
        return []
    worst = worst_episodes(metrics, episodes, count)
    traces = trace_episodes(env, env_params, agent, worst, seed, deterministic)
    return write_pictures(env, env_params, traces, out)
