"""Kinematic backend: exact integration, collision response, no penetration, noise."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from legnav_jax import actuation, robots
from legnav_jax.envs.kinematic import KinematicBackend, integrate_twist, slide

SPOT = robots.load("spot")
# A 6 m x 4 m room with 0.1 m walls and a pillar in the middle.
ROOM = jnp.array(
    [[0, 0, 6, 0.1], [0, 3.9, 6, 4], [0, 0, 0.1, 4], [5.9, 0, 6, 4], [2.8, 1.6, 3.2, 2.4]],
    jnp.float32,
)


def test_integrate_twist_matches_fine_euler():
    pose = jnp.array([1.0, 2.0, 0.3])
    twist = jnp.array([0.5, -0.2, 0.3])
    exact = integrate_twist(pose, twist, jnp.asarray(1.0))
    p = np.array(pose, np.float64)
    n = 100000
    for _ in range(n):
        c, s = np.cos(p[2]), np.sin(p[2])
        p = p + np.array([c * 0.5 + s * 0.2, s * 0.5 - c * 0.2, 0.3]) / n
    np.testing.assert_allclose(exact, p, atol=1e-5)


def test_integrate_twist_straight_line_and_pure_rotation():
    # wz = 0: a straight line along the heading; wz only: rotation in place.
    pose = jnp.array([0.0, 0.0, jnp.pi / 2])
    np.testing.assert_allclose(
        integrate_twist(pose, jnp.array([0.5, 0.0, 0.0]), jnp.asarray(2.0)),
        [0.0, 1.0, np.pi / 2],
        atol=1e-6,
    )
    np.testing.assert_allclose(
        integrate_twist(pose, jnp.array([0.0, 0.0, 0.3]), jnp.asarray(1.0)),
        [0.0, 0.0, np.pi / 2 + 0.3],
        atol=1e-6,
    )


@pytest.fixture(scope="module")
def move():
    backend = KinematicBackend(footprint=SPOT.footprint)
    return backend, jax.jit(backend.move)


def test_free_motion_moves_by_the_command(move):
    backend, step = move
    st_ = backend.init(None, jax.random.key(0), ROOM, jnp.array([1.0, 1.0, 0.0]))
    st2, motion = step(None, st_, jnp.array([0.5, 0.0, 0.0]), jax.random.key(1))
    np.testing.assert_allclose(motion.pose, [1.5, 1.0, 0.0], atol=1e-6)
    assert not motion.collided and not motion.invalid and not motion.fell
    # The input state is not mutated.
    np.testing.assert_array_equal(st_.pose, [1.0, 1.0, 0.0])


def test_contact_reverts_and_counts(move):
    backend, step = move
    # Spot's nose is 0.55 m ahead of the centre: at x = 5.0 the front is at 5.55 and a
    # 0.5 m step puts it inside the wall at 5.9.
    start = jnp.array([5.0, 1.0, 0.0])
    st_ = backend.init(None, jax.random.key(0), ROOM, start)
    _, motion = step(None, st_, jnp.array([0.5, 0.0, 0.0]), jax.random.key(1))
    assert motion.collided
    np.testing.assert_allclose(motion.pose, start)


def test_slide_keeps_the_free_component():
    backend = KinematicBackend(footprint=SPOT.footprint, response=slide)
    start = jnp.array([5.0, 1.0, 0.0])
    st_ = backend.init(None, jax.random.key(0), ROOM, start)
    # Diagonal motion into the right wall: x is blocked, y is free.
    _, motion = backend.move(None, st_, jnp.array([0.5, 0.4, 0.0]), jax.random.key(1))
    assert motion.collided
    assert motion.pose[0] == pytest.approx(5.0, abs=1e-6)
    assert motion.pose[1] > 1.2


def test_collisions_fall_at_the_given_rate_and_free_steps_never():
    backend = KinematicBackend(footprint=SPOT.footprint, fall_on_collision=0.3)
    keys = jax.random.split(jax.random.key(3), 4000)

    def fell(start, key):
        st_ = backend.init(None, key, ROOM, start)
        return backend.move(None, st_, jnp.array([0.5, 0.0, 0.0]), key)[1].fell

    into_wall = jax.vmap(fell, (None, 0))(jnp.array([5.0, 1.0, 0.0]), keys)
    free = jax.vmap(fell, (None, 0))(jnp.array([1.0, 1.0, 0.0]), keys)
    assert abs(float(into_wall.mean()) - 0.3) < 0.03  # 4.4 binomial standard errors
    assert not bool(free.any())


def test_fall_on_collision_leaves_the_actuation_draws_alone():
    # The fall draw has a key of its own: with the same key, the noisy motion is that of
    # the paper's simulator, and probability 1 makes every collision a fall.
    coupled = actuation.PRESETS["coupled"]
    plain = KinematicBackend(footprint=SPOT.footprint, actuation=coupled)
    falling = KinematicBackend(footprint=SPOT.footprint, actuation=coupled, fall_on_collision=1.0)
    for start in ([1.0, 1.0, 0.0], [5.0, 1.0, 0.0]):
        key = jax.random.key(7)
        moves = [
            b.move(
                None, b.init(None, key, ROOM, jnp.array(start)), jnp.array([0.5, 0.1, 0.2]), key
            )[1]
            for b in (plain, falling)
        ]
        np.testing.assert_array_equal(moves[0].pose, moves[1].pose)
        assert bool(moves[1].collided) == (start[0] == 5.0)
        assert bool(moves[1].fell) == bool(moves[1].collided) and not bool(moves[0].fell)


def test_fall_on_collision_must_be_a_probability():
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        KinematicBackend(footprint=SPOT.footprint, fall_on_collision=1.5)


def test_nan_command_is_invalid_and_does_not_move(move):
    backend, step = move
    start = jnp.array([1.0, 1.0, 0.0])
    st_ = backend.init(None, jax.random.key(0), ROOM, start)
    _, motion = step(None, st_, jnp.array([jnp.nan, 0.0, 0.0]), jax.random.key(1))
    assert motion.invalid
    np.testing.assert_allclose(motion.pose, start)


def _dense_overlap(boxes: np.ndarray, pose: np.ndarray, length: float, width: float) -> bool:
    """Independent check: dense points of the footprint strictly inside a box (1 mm margin)."""
    u, v = np.meshgrid(
        np.linspace(-length / 2, length / 2, 45), np.linspace(-width / 2, width / 2, 21)
    )
    c, s = np.cos(pose[2]), np.sin(pose[2])
    x = pose[0] + c * u - s * v
    y = pose[1] + s * u + c * v
    eps = 1e-3
    for b in boxes:
        inside = (x > b[0] + eps) & (x < b[2] - eps) & (y > b[1] + eps) & (y < b[3] - eps)
        if inside.any():
            return True
    return False


@pytest.fixture(scope="module")
def rollout():
    backend = KinematicBackend(footprint=SPOT.footprint, actuation=actuation.PRESETS["coupled"])

    @jax.jit
    def run(actions, key):
        st_ = backend.init(None, key, ROOM, jnp.array([1.0, 1.0, 0.0]))

        def body(carry, xs):
            a, k = xs
            carry, motion = backend.move(None, carry, a * jnp.array([0.5, 0.5, 0.3]), k)
            return carry, motion.pose

        keys = jax.random.split(key, actions.shape[0])
        return jax.lax.scan(body, st_, (actions, keys))[1]

    return run


@settings(max_examples=25, deadline=None)
@given(
    actions=st.lists(st.tuples(*[st.floats(-1, 1, width=32)] * 3), min_size=40, max_size=40),
    seed=st.integers(0, 2**16),
)
def test_random_actions_never_penetrate(rollout, actions, seed):
    poses = np.asarray(rollout(jnp.asarray(actions, jnp.float32), jax.random.key(seed)))
    for pose in poses:
        fp = SPOT.footprint
        assert not _dense_overlap(np.asarray(ROOM), pose, fp.length, fp.width)


def test_same_key_same_motion(rollout):
    actions = jax.random.uniform(jax.random.key(3), (40, 3), minval=-1, maxval=1)
    a = rollout(actions, jax.random.key(7))
    b = rollout(actions, jax.random.key(7))
    c = rollout(actions, jax.random.key(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_disc_collides_by_distance_to_the_nearest_box_point_whatever_the_yaw():
    from legnav_jax.scenes.geometry import disc_overlaps, footprint_overlaps

    wall = jnp.array([[1.0, -1.0, 2.0, 1.0]], jnp.float32)  # face at x = 1
    radius = SPOT.footprint.inscribed_radius  # 0.25 m
    for yaw in (0.0, 0.7, 1.5):
        near = jnp.array([1.0 - 0.99 * radius, 0.0, yaw])
        far = jnp.array([1.0 - 1.01 * radius, 0.0, yaw])
        assert bool(disc_overlaps(wall, near, SPOT.footprint))
        assert not bool(disc_overlaps(wall, far, SPOT.footprint))
    # Past a corner the nearest point is the corner: distance hypot(0.15, 0.15) < 0.25.
    assert bool(disc_overlaps(wall, jnp.array([0.85, 1.15, 0.0]), SPOT.footprint))
    assert not bool(disc_overlaps(wall, jnp.array([0.8, 1.2, 0.0]), SPOT.footprint))
    # Spot's 1.1 m box reaches the wall where its disc does not.
    assert bool(footprint_overlaps(wall, jnp.array([0.5, 0.0, 0.0]), SPOT.footprint))
    assert not bool(disc_overlaps(wall, jnp.array([0.5, 0.0, 0.0]), SPOT.footprint))


def test_navmesh_implementation_slides_a_disc_and_the_option_reaches_the_backend():
    from legnav_jax.envs.kinematic import make_backend
    from legnav_jax.tasks.pointnav import PointNavConfig

    options = PointNavConfig(collision_response="slide", footprint_shape="disc")
    backend, _ = make_backend(SPOT, options)
    assert backend.shape == "disc" and backend.response is slide
    # 0.5 m from the right wall's face at 5.9: the box (nose 0.55 m ahead) already hits
    # it on a step forward-left, the disc (0.25 m) does not.
    start = jnp.array([5.3, 1.0, 0.0])
    box = KinematicBackend(footprint=SPOT.footprint)
    cmd = jnp.array([0.3, 0.3, 0.0])
    _, hit = box.move(None, box.init(None, None, ROOM, start), cmd, jax.random.key(0))
    _, free = backend.move(None, backend.init(None, None, ROOM, start), cmd, jax.random.key(0))
    assert bool(hit.collided) and not bool(free.collided)
    np.testing.assert_allclose(free.pose[:2], [5.6, 1.3], atol=1e-5)
    # Into the wall, the disc keeps the free y part of the move.
    start = jnp.array([5.5, 1.0, 0.0])
    _, slid = backend.move(None, backend.init(None, None, ROOM, start), cmd, jax.random.key(0))
    assert bool(slid.collided)
    assert slid.pose[0] == pytest.approx(5.5, abs=1e-6) and slid.pose[1] > 1.25
    with pytest.raises(ValueError, match="unknown footprint shape 'hexagon'"):
        make_backend(SPOT, PointNavConfig(footprint_shape="hexagon"))
