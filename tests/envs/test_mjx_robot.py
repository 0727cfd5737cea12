"""The MJX robot apart from navigation: factors against C MuJoCo references, contact
sensors, the height-field surface, torques, randomisation."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from legnav_jax import robot_model
from legnav_jax.envs import factors as factors_lib
from legnav_jax.envs import mjx_robot

ROBOT = "a1"


@pytest.fixture(scope="module")
def a1():
    robot = mjx_robot.make_robot(ROBOT)
    return robot, robot.default_params()


def _factors(**changes):
    return factors_lib.nominal_factors().replace(
        **{k: jnp.asarray(v, jnp.float32) for k, v in changes.items()}
    )


def test_factor_count_matches_the_models_motors(a1):
    robot, _ = a1
    assert factors_lib.NUM_MOTORS == robot_model.NUM_JOINTS == robot.mj_model.nu
    vector = factors_lib.privileged_factors(factors_lib.nominal_factors(), jnp.float32(0.0))
    assert vector.shape == (factors_lib.NUM_FACTORS,)
    np.testing.assert_array_equal(vector, factors_lib.NOMINAL_PRIVILEGED)


def test_privileged_factors_follow_rmas_e_t_layout():
    f = _factors(
        friction=0.3, payload=2.5, payload_pos=[0.05, -0.02], motor_strength=np.arange(12) / 10
    )
    e = np.asarray(factors_lib.privileged_factors(f, jnp.float32(0.07)))
    np.testing.assert_allclose(e[:3], [2.5, 0.05, -0.02], rtol=1e-6)  # mass and its position
    np.testing.assert_allclose(e[3:15], np.arange(12) / 10, rtol=1e-6)  # motor strengths
    np.testing.assert_allclose(e[15:], [0.3, 0.07], rtol=1e-6)  # friction, terrain height


def test_the_payload_is_the_point_mass_a_child_body_would_be(a1):
    """A payload factor gives the mass matrix of C MuJoCo's model with a point-mass body
    welded to the trunk at that spot (up to the products of inertia, which are dropped)."""
    robot, params = a1
    payload, pos = 3.0, (0.08, -0.03)
    spec = mujoco.MjSpec.from_file(str(robot_model.model_path(ROBOT)))
    trunk_com = robot.mj_model.body_ipos[robot.trunk_id]
    body = spec.body(robot_model.TRUNK_BODY).add_body(name="payload")
    body.mass = payload
    body.ipos = [trunk_com[0] + pos[0], trunk_com[1] + pos[1], trunk_com[2]]
    body.inertia = [1e-9, 1e-9, 1e-9]
    body.explicitinertial = True
    reference = spec.compile()
    qpos = np.asarray(robot.standing_qpos, np.float64)

    def full_mass_matrix(model, qpos):
        data = mujoco.MjData(model)
        mujoco.mj_setConst(model, data)  # the subtree masses C MuJoCo caches
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        dense = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, dense)
        return dense

    model = mjx_robot.apply_factors(robot, params, _factors(payload=payload, payload_pos=pos))
    ours = robot.mj_model.__copy__()
    trunk = robot.trunk_id
    ours.body_mass[trunk] = float(model.body_mass[trunk])
    ours.body_ipos[trunk] = np.asarray(model.body_ipos[trunk])
    ours.body_inertia[trunk] = np.asarray(model.body_inertia[trunk])
    want, got = full_mass_matrix(reference, qpos), full_mass_matrix(ours, qpos)
    # The products of inertia of the offset are m x y about z (and 0 about the others).
    np.testing.assert_allclose(got, want, atol=payload * abs(pos[0] * pos[1]) + 1e-6)
    np.testing.assert_allclose(got[:3, :3], want[:3, :3], rtol=1e-6)  # the total mass
    # With the payload on an axis there are no products of inertia: exact.
    on_axis = mjx_robot.apply_factors(
        robot, params, _factors(payload=payload, payload_pos=(0.1, 0))
    )
    ours.body_mass[trunk] = float(on_axis.body_mass[trunk])
    ours.body_ipos[trunk] = np.asarray(on_axis.body_ipos[trunk])
    ours.body_inertia[trunk] = np.asarray(on_axis.body_inertia[trunk])
    body.ipos = [trunk_com[0] + 0.1, trunk_com[1], trunk_com[2]]
    np.testing.assert_allclose(
        full_mass_matrix(ours, qpos), full_mass_matrix(spec.compile(), qpos), atol=1e-5
    )


def test_no_payload_and_nominal_factors_leave_the_model_exactly_as_written(a1):
    robot, params = a1
    model = mjx_robot.apply_factors(robot, params, factors_lib.nominal_factors())
    for name in ("body_mass", "body_ipos", "body_inertia", "geom_friction"):
        np.testing.assert_array_equal(getattr(model, name), getattr(params.model, name), name)


def test_motor_strength_scales_each_torque_before_the_limits_clip(a1):
    robot, _ = a1
    desired = jnp.linspace(-50.0, 50.0, 12)
    strength = jnp.linspace(0.5, 1.5, 12)
    tau = mjx_robot.torque(robot, _factors(motor_strength=strength), desired)
    limit = robot.torque_limit[:, 1]
    np.testing.assert_allclose(tau, np.clip(strength * desired, -limit, limit), rtol=1e-6)
    assert np.abs(np.asarray(tau)).max() == pytest.approx(float(limit.max()))


def test_contact_sensors_count_the_contacts_that_mjx_and_mujoco_find():
    """Standing A1 with wall slot 0 moved into its front legs and pillar slot 0 (an upright
    capsule) into its trunk's rear: every foot touches the floor and both slots touch the
    robot, in MJX's sensors and in C MuJoCo's alike."""
    robot = mjx_robot.make_robot(ROBOT)
    m = robot.mj_model
    slot = int(robot.wall_ids[0])
    m.geom_pos[slot] = (0.3, 0.0, 0.3)
    m.geom_size[slot] = (0.1, 0.5, 0.3)
    m.geom_rbound[slot] = np.linalg.norm(m.geom_size[slot])
    m.geom_aabb[slot] = (0.0, 0.0, 0.0, *m.geom_size[slot])  # C MuJoCo's broadphase box
    # The pillar (its parked radius, 0.1 m) 7 cm into the trunk's capsules, which reach
    # x = -0.1335. C MuJoCo's midphase keeps the world body's bounding-volume tree of
    # compile time, which has the pillar parked (MJX has no midphase).
    pillar = int(robot.pillar_ids[0])
    m.geom_pos[pillar] = (-0.15, 0.0, 1.25)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE
    d = mujoco.MjData(m)
    d.qpos[:] = robot.standing_qpos
    d.qpos[2] -= 1e-3  # the feet 1 mm into the floor (standing, they only touch it)
    mujoco.mj_forward(m, d)
    data = jax.jit(mjx.forward)(mjx.put_model(m), mjx.put_data(m, d))
    assert np.asarray(mjx_robot.foot_contacts(robot, data)).all()
    assert bool(mjx_robot.wall_contact(robot, data))
    counts = np.asarray(mjx_robot.contact_counts(data, robot.wall_sensors))
    # The sensor counts MJX's own penetrating contacts with the slot (its contact list
    # is private; the sensor is how the backend reads it).
    contact = data._impl.contact
    mine = np.any(np.asarray(contact.geom) == slot, axis=-1) & (np.asarray(contact.dist) < 0)
    assert counts[0] == mine.sum() > 0 and not counts[1:].any()
    pillars = np.asarray(mjx_robot.contact_counts(data, robot.pillar_sensors))
    mine = np.any(np.asarray(contact.geom) == pillar, axis=-1) & (np.asarray(contact.dist) < 0)
    assert pillars[0] == mine.sum() > 0 and not pillars[1:].any()
    # C MuJoCo finds the same contacts (its box-capsule routine makes fewer points).
    np.testing.assert_array_equal(counts > 0, d.sensordata[robot.wall_sensors] > 0)
    np.testing.assert_array_equal(pillars > 0, d.sensordata[robot.pillar_sensors] > 0)
    np.testing.assert_array_equal(d.sensordata[robot.foot_sensors] > 0, [True] * 4)
    # Lifted off the floor, no foot touches it.
    d.qpos[2] += 0.2
    mujoco.mj_forward(m, d)
    data = jax.jit(mjx.forward)(mjx.put_model(m), mjx.put_data(m, d))
    assert not np.asarray(mjx_robot.foot_contacts(robot, data)).any()


def test_terrain_height_is_the_surface_mujoco_collides_with():
    config = mjx_robot.PhysicsConfig(terrain_cells=6, terrain_size=3.0, terrain_max_height=0.2)
    robot = mjx_robot.make_robot(ROBOT, config)
    params = robot.default_params()
    factors = _factors(terrain_scale=0.15)
    m = robot.mj_model
    model = mjx_robot.apply_factors(robot, params, factors)
    m.hfield_data[:] = np.asarray(model.hfield_data)
    d = mujoco.MjData(m)
    d.qpos[:] = robot.standing_qpos
    d.qpos[2] += 5.0  # the robot out of the way of the rays
    mujoco.mj_forward(m, d)
    points = np.random.default_rng(0).uniform(0.05, 2.95, (40, 2))
    floor = robot_model.geom_ids(m, (robot_model.FLOOR_GEOM,))[0]
    geomid = np.zeros(1, np.int32)
    want = []
    for x, y in points:
        dist = mujoco.mj_ray(
            m, d, np.array([x, y, 1.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid
        )
        assert geomid[0] == floor
        want.append(1.0 - dist)
    got = mjx_robot.terrain_height(robot, params, factors, jnp.asarray(points, jnp.float32))
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert float(np.ptp(np.asarray(got))) > 0.05  # the points do sample a rough floor


def test_randomize_draws_within_the_ranges_and_anew_for_every_key(a1):
    robot, params = a1
    ranges = factors_lib.Randomization(
        friction=(0.2, 2.0), payload=(1.0, 5.0), payload_x=(-0.1, 0.1), motor_strength=(0.9, 1.1)
    )
    params = params.replace(randomization=ranges)
    draws = jax.vmap(lambda k: mjx_robot.randomize(params, k))(
        jax.random.split(jax.random.key(0), 256)
    )
    for name, values in (
        ("friction", draws.friction),
        ("payload", draws.payload),
        ("payload_x", draws.payload_pos[:, 0]),
        ("motor_strength", draws.motor_strength),
    ):
        low, high = getattr(ranges, name)
        values = np.asarray(values)
        assert values.min() >= low and values.max() <= high, name
        assert np.ptp(values) > 0.5 * (high - low), f"{name} does not cover its range"
    # A fixed factor is exactly its value; motors are drawn one by one.
    np.testing.assert_array_equal(draws.payload_pos[:, 1], 0.0)
    np.testing.assert_array_equal(draws.terrain_scale, 0.0)
    assert np.unique(np.asarray(draws.motor_strength[0])).size == 12
    nominal = mjx_robot.randomize(robot.default_params(), jax.random.key(1))
    jax.tree_util.tree_map(np.testing.assert_array_equal, nominal, factors_lib.nominal_factors())


def test_bad_randomizations_are_refused():
    with pytest.raises(ValueError, match="friction needs finite low <= high"):
        factors_lib.Randomization(friction=(2.0, 1.0))
    with pytest.raises(ValueError, match="must be > 0"):
        factors_lib.Randomization(motor_strength=(0.0, 1.0))
    with pytest.raises(ValueError, match="must be >= 0"):
        factors_lib.Randomization(payload=(-1.0, 1.0))
    with pytest.raises(ValueError, match="unknown randomization 'ice'; use one of none, seed"):
        factors_lib.get_randomization("ice")
    robot = mjx_robot.make_robot(
        ROBOT, mjx_robot.PhysicsConfig(terrain_cells=4, terrain_max_height=0.1)
    )
    with pytest.raises(ValueError, match="exceeds the height field's terrain_max_height"):
        robot.default_params(factors_lib.RANDOMIZATIONS["seed"])


def test_a_fall_is_a_sunk_or_a_tilted_trunk(a1):
    robot, params = a1
    factors = factors_lib.nominal_factors()
    qpos = jnp.asarray(robot.standing_qpos)
    data = mjx.make_data(params.model)
    start = mjx_robot.clearance(robot, params, factors, qpos)

    def fallen(qpos):
        d = data.replace(qpos=qpos)
        return bool(
            mjx_robot.fallen(robot, d, mjx_robot.clearance(robot, params, factors, qpos), start)
        )

    assert not fallen(qpos)
    drop = robot.config.fall_height_drop
    assert not fallen(qpos.at[2].add(-0.9 * drop)) and fallen(qpos.at[2].add(-1.1 * drop))
    tilt = robot.config.fall_tilt
    for angle, falls in ((0.9 * tilt, False), (1.1 * tilt, True)):
        roll = jnp.array([jnp.cos(angle / 2), jnp.sin(angle / 2), 0.0, 0.0])
        pitch = jnp.array([jnp.cos(angle / 2), 0.0, jnp.sin(angle / 2), 0.0])
        assert fallen(qpos.at[robot_model.ROOT_QUAT].set(roll)) == falls
        assert fallen(qpos.at[robot_model.ROOT_QUAT].set(pitch)) == falls


def test_the_rough_floor_is_smooth_value_noise_spanning_its_scale():
    pattern = mjx_robot.terrain_pattern(128, 12.0)
    assert pattern.shape == (128, 128) and pattern.min() == 0.0 and pattern.max() == 1.0
    # Neighbouring corners 9.4 cm apart differ by at most 0.15 of the scale (a 3.5 cm step
    # at the seed's 0.23 m): mounds and bumps, not a bed of nails.
    assert np.abs(np.diff(pattern, axis=0)).max() < 0.15
    assert np.abs(np.diff(pattern, axis=1)).max() < 0.15
    np.testing.assert_array_equal(pattern, mjx_robot.terrain_pattern(128, 12.0))
    assert not np.array_equal(pattern, mjx_robot.terrain_pattern(128, 12.0, seed=1))
