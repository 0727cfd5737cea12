"""Glass panes: across the episode's path, felt by collisions and the geodesic, unseen by
the depth camera; left out where they would block the way."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax import robots
from legnav_jax.scenes import dataset, glass
from legnav_jax.scenes.geometry import render_depth
from legnav_jax.scenes.layout import Layout
from legnav_jax.scenes.types import PAD_BOX
from legnav_jax.tasks.pointnav import PointNavConfig, make_env

SPOT = robots.load("spot")


def _corridor(inner_width: float, starts: np.ndarray, goal: np.ndarray):
    """An 8 m corridor with 0.1 m walls and ``inner_width`` m between them; one episode
    per start, all to ``goal``."""
    depth = inner_width + 0.2
    layout = Layout(
        boxes=np.array(
            [[0, 0, 8, 0.1], [0, depth - 0.1, 8, depth], [0, 0, 0.1, depth], [7.9, 0, 8, depth]],
            np.float32,
        ),
        extent=(8.0, depth),
        seed=0,
    )
    return dataset.hand_made_bank(layout, SPOT, starts, goal)


GOAL = np.array([6.5, 1.5], np.float32)
STARTS = np.array([[2.5, 1.5, 0.0], [1.0, 1.0, 0.0]], np.float32)


def test_a_pane_stands_across_the_path_and_lengthens_it():
    bank, episodes = _corridor(2.8, STARTS, GOAL)
    out, eps, has_pane = glass.add_glass_panes(bank, episodes, SPOT)
    assert has_pane.tolist() == [True, True]
    assert out.num_scenes == 2 and np.asarray(eps.scene).tolist() == [0, 1]
    transparent = np.asarray(out.transparent)
    assert transparent.sum(axis=1).tolist() == [1, 1]
    pane = np.asarray(out.boxes)[0][transparent[0]][0]
    # 1 m down a straight path along x: thin in x (2 cm), 1 m across in y, centred on it.
    np.testing.assert_allclose(pane[2] - pane[0], 0.02, atol=1e-6)
    np.testing.assert_allclose(pane[3] - pane[1], 1.0, atol=1e-6)
    np.testing.assert_allclose((pane[0] + pane[2]) / 2, 3.5, atol=0.06)
    np.testing.assert_allclose((pane[1] + pane[3]) / 2, 1.5, atol=0.06)
    # The detour around it is in the geodesic, and the rest of the scene is unchanged.
    before, after = np.asarray(episodes.start_geodesic), np.asarray(eps.start_geodesic)
    assert after[0] > before[0] + 0.1
    kept = np.asarray(out.boxes)[0][~transparent[0]]
    np.testing.assert_array_equal(kept, np.asarray(bank.boxes)[0][: len(kept)])


def test_the_depth_camera_sees_through_the_pane_and_the_body_does_not():
    bank, episodes = _corridor(2.8, STARTS[:1], GOAL)
    out, eps, _ = glass.add_glass_panes(bank, episodes, SPOT)
    pose = jnp.asarray(STARTS[0])
    cam = SPOT.camera

    def centre_depth(boxes):
        img = render_depth(boxes, pose, cam, 33, 3)
        return float(img[1, 16]) * (cam.max_depth - cam.min_depth) + cam.min_depth

    seen, everything = centre_depth(out.seen_boxes(0)), centre_depth(out.boxes[0])
    to_pane = 3.5 - 0.01 - (2.5 + cam.forward)
    np.testing.assert_allclose(everything, to_pane, atol=0.06)  # the pane, if it were seen
    assert seen > to_pane + 1.0  # through it, to the far end
    # Walking straight at it collides in the kinematic backend.
    env, params = make_env(PointNavConfig(robot="spot"), out, eps)
    state = jax.jit(env.reset_to)(params, jax.random.key(0), jnp.int32(0))
    step = jax.jit(env.step)
    for _ in range(4):
        state = step(params, state, jnp.array([1.0, 0.0, 0.0]))
    assert float(state.metrics.collisions) > 0
    assert np.asarray(state.obs.privileged.pose)[0] < 3.5


def test_no_pane_where_it_would_block_the_way_or_no_slot_is_left():
    # A 0.8 m corridor: a 1 m pane closes it, so the episode keeps its scene.
    goal = np.array([6.5, 0.5], np.float32)
    bank, episodes = _corridor(0.8, np.array([[2.5, 0.5, 0.0]], np.float32), goal)
    out, eps, has_pane = glass.add_glass_panes(bank, episodes, SPOT)
    assert not has_pane[0] and not np.asarray(out.transparent).any()
    np.testing.assert_allclose(eps.start_geodesic, episodes.start_geodesic)
    # Every slot taken: no room for a pane.
    pad = jnp.asarray(PAD_BOX[: bank.boxes.shape[-1]])
    full = bank.replace(boxes=jnp.where(bank.boxes == pad, 0.0, bank.boxes))
    _, _, has_pane = glass.add_glass_panes(full, episodes, SPOT)
    assert not has_pane[0]
    with pytest.raises(ValueError, match="width must be > 0"):
        glass.GlassConfig(width=0.0)


def test_the_top_down_picture_draws_the_pane_as_glass():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from legnav_jax.episode_plot import EpisodeTrace, draw_episode

    bank, episodes = _corridor(2.8, STARTS[:1], GOAL)
    out, _, _ = glass.add_glass_panes(bank, episodes, SPOT)
    poses = np.array([STARTS[0], STARTS[0] + [0.5, 0.0, 0.0]])
    metrics = {"success": 0.0, "spl": 0.0, "episode_length": 1.0, "collisions": 0.0}
    trace = EpisodeTrace(0, poses, np.array([False]), False, metrics)
    fig, ax = plt.subplots()
    draw_episode(
        ax,
        np.asarray(out.boxes[0]),
        np.asarray(out.extent[0]),
        np.asarray(out.geodesic[0]),
        out.resolution,
        GOAL,
        SPOT.nav.success_radius,
        trace,
        transparent=np.asarray(out.transparent[0]),
    )
    colors = [matplotlib.colors.to_hex(p.get_facecolor()) for p in ax.patches]
    assert colors.count(matplotlib.colors.to_hex("tab:cyan")) == 1
    assert colors.count(matplotlib.colors.to_hex("0.35")) == 4  # the corridor's walls
    plt.close(fig)


def test_eval_counts_the_episodes_that_got_a_pane():
    from types import SimpleNamespace

    from legnav_jax import eval as eval_cli

    scenes = SimpleNamespace(transparent=np.array([[False, False], [False, True], [True, False]]))
    params = SimpleNamespace(scenes=scenes, episodes=SimpleNamespace(scene=np.array([0, 1, 2, 1])))
    assert eval_cli.glass_pane_episodes(params, np.array([0, 1, 2, 3])) == 3
    assert eval_cli.glass_pane_episodes(params, np.array([0, 0])) == 0
    none = SimpleNamespace(scenes=SimpleNamespace(transparent=None), episodes=params.episodes)
    assert eval_cli.glass_pane_episodes(none, np.array([1])) == 0
