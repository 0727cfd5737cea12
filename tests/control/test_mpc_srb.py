"""Single-rigid-body model and condensed MPC QP: hand-derived cases and integration checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.control import qp as qp_lib
from legnav_jax.control import srb

CONFIG = srb.SrbConfig(mu=0.5)
INERTIA = jnp.diag(jnp.array([0.032, 0.076, 0.092]))
BODY = srb.Body(mass=jnp.float32(12.5), inertia=INERTIA)
# Four feet symmetric about the centre of mass, 0.27 m below it.
SYMMETRIC_FEET = jnp.array(
    [[0.18, -0.13, -0.27], [0.18, 0.13, -0.27], [-0.18, -0.13, -0.27], [-0.18, 0.13, -0.27]]
)


def test_zero_yaw_dynamics_structure():
    a, b = srb.continuous_dynamics(BODY, jnp.float32(0.0), SYMMETRIC_FEET)
    # Attitude rate is the world angular velocity, position rate the velocity, and the
    # gravity state feeds v_z only.
    np.testing.assert_allclose(a[srb.RPY, srb.OMEGA], np.eye(3))
    np.testing.assert_allclose(a[srb.POS, srb.VEL], np.eye(3))
    assert float(a[11, srb.GRAVITY]) == 1.0
    assert int(jnp.count_nonzero(a)) == 3 + 3 + 1
    # Forces change only omega and v; every foot pushes the trunk by f / m.
    assert float(jnp.abs(b[: srb.OMEGA.start]).max()) == 0.0
    assert float(jnp.abs(b[srb.GRAVITY]).max()) == 0.0
    for i in range(srb.NUM_FEET):
        cols = slice(3 * i, 3 * i + 3)
        np.testing.assert_allclose(b[srb.VEL, cols], np.eye(3) / 12.5, rtol=1e-6)
        # Torque of f about the CoM: r x f; e.g. f_z at r = (x, y, z) gives (y f_z, -x f_z, 0).
        r = np.asarray(SYMMETRIC_FEET[i])
        expected = np.linalg.inv(np.asarray(INERTIA)) @ np.array(
            [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]
        )
        np.testing.assert_allclose(b[srb.OMEGA, cols], expected, rtol=1e-5)


def test_yaw_rotates_attitude_kinematics_and_inertia():
    yaw = jnp.float32(np.pi / 2)
    a, b = srb.continuous_dynamics(BODY, yaw, SYMMETRIC_FEET)
    # d(yaw)/dt = w_z whatever the yaw; at yaw 90 deg d(roll)/dt = w_y, d(pitch)/dt = -w_x.
    np.testing.assert_allclose(a[srb.RPY, srb.OMEGA], [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-6)
    # A pure vertical force at the first foot: world torque (y f, -x f, 0), and the world
    # inertia at yaw 90 deg swaps the body's x and y inertias.
    r = np.asarray(SYMMETRIC_FEET[0])
    domega = np.asarray(b[srb.OMEGA, 2])
    np.testing.assert_allclose(domega, [r[1] / 0.076, -r[0] / 0.032, 0.0], rtol=1e-5, atol=1e-6)


def test_discretisation_matches_fine_euler_integration():
    rng = np.random.default_rng(3)
    feet = SYMMETRIC_FEET + jnp.asarray(rng.normal(0.0, 0.05, (4, 3)), jnp.float32)
    a, b = srb.continuous_dynamics(BODY, jnp.float32(0.7), feet)
    ad, bd = srb.discretise(a, b, CONFIG.dt)
    x0 = srb.make_state(
        jnp.asarray(rng.normal(0, 0.1, 3)),
        jnp.asarray([0.1, -0.2, 0.27]),
        jnp.asarray(rng.normal(0, 0.5, 3)),
        jnp.asarray(rng.normal(0, 0.5, 3)),
        CONFIG.gravity,
    )
    f = jnp.asarray(rng.normal(0.0, 30.0, 12), jnp.float32)
    a64, b64 = np.asarray(a, np.float64), np.asarray(b, np.float64)
    x = np.asarray(x0, np.float64)
    substeps = 10000
    h = CONFIG.dt / substeps
    for _ in range(substeps):
        x = x + h * (a64 @ x + b64 @ np.asarray(f, np.float64))
    predicted = np.asarray(ad @ x0 + bd @ f, np.float64)
    # Euler's error is O(h) = 2.5e-6 relative to the change over one step.
    np.testing.assert_allclose(predicted, x, atol=2e-5)


def test_condensed_matrices_match_rollout():
    rng = np.random.default_rng(4)
    x0 = srb.make_state(
        jnp.zeros(3),
        jnp.array([0.0, 0.0, 0.27]),
        jnp.array([0.1, 0.0, 0.2]),
        jnp.array([0.2, 0.0, 0.0]),
        CONFIG.gravity,
    )
    forces = jnp.asarray(rng.normal(0.0, 20.0, (CONFIG.horizon, 12)), jnp.float32)
    a, b = srb.continuous_dynamics(BODY, x0[srb.YAW], SYMMETRIC_FEET)
    aqp, bqp = srb.condense(*srb.discretise(a, b, CONFIG.dt), CONFIG.horizon)
    stacked = (aqp @ x0 + bqp @ forces.reshape(-1)).reshape(CONFIG.horizon, srb.STATE_SIZE)
    rolled = srb.rollout(CONFIG, BODY, x0, SYMMETRIC_FEET, forces)
    np.testing.assert_allclose(stacked, rolled, atol=1e-4)


def test_reference_trajectory_integrates_command():
    x0 = srb.make_state(
        jnp.array([0.1, -0.1, np.pi / 2]),
        jnp.array([1.0, 2.0, 0.2]),
        jnp.zeros(3),
        jnp.zeros(3),
        CONFIG.gravity,
    )
    ref = srb.reference_trajectory(CONFIG, x0, jnp.array([0.4, 0.0, 0.0]), jnp.float32(0.27))
    # Facing +y, a forward command moves along +y at 0.4 m/s: 0.1 m after 10 x 0.025 s.
    np.testing.assert_allclose(ref[-1, srb.POS], [1.0, 2.1, 0.27], atol=1e-5)
    np.testing.assert_allclose(ref[:, srb.VEL], np.tile([0.0, 0.4, 0.0], (10, 1)), atol=1e-6)
    np.testing.assert_allclose(ref[:, 0:2], 0.0)
    turning = srb.reference_trajectory(CONFIG, x0, jnp.array([0.0, 0.0, 0.4]), jnp.float32(0.27))
    np.testing.assert_allclose(
        turning[:, srb.YAW], np.pi / 2 + 0.4 * 0.025 * np.arange(1, 11), rtol=1e-6
    )


def standing_qp(config, contacts):
    x0 = srb.make_state(
        jnp.zeros(3), jnp.array([0.0, 0.0, 0.27]), jnp.zeros(3), jnp.zeros(3), config.gravity
    )
    ref = srb.reference_trajectory(config, x0, jnp.zeros(3), jnp.float32(0.27))
    return srb.build_qp(config, BODY, x0, SYMMETRIC_FEET, contacts, ref)


def solved_forces(qp, horizon, iterations=400):
    sol = qp_lib.solve(qp_lib.ADMMConfig(iterations=iterations), qp)
    # Feasible to the solver's tolerance; the dual residual of these float32 solves sits
    # near its floor (~1e-4, the tolerance itself), where the XLA version moves it (the
    # two-stance-feet problem: 6.8e-5 with jax 0.10.2, 2.1e-4 with 0.11.2), so it gets a
    # looser bound here; the force assertions of each test check the optimum itself.
    assert bool(sol.finite)
    assert float(sol.primal_residual) < 1e-4
    assert float(sol.dual_residual) < 5e-4
    return sol.x.reshape(horizon, 4, 3)


def test_one_step_vertical_velocity_tracking_by_hand():
    # Horizon 1, only v_z weighted (w): with S the sum of the scaled normal forces,
    # v_z1 = g dt (S - 1) and the cost is (w (g dt (S - 1))^2 + alpha (m g)^2 |u|^2) / 2.
    # Symmetry splits S equally (|u|^2 = S^2 / 4), so
    # S = w (g dt)^2 / (w (g dt)^2 + alpha (m g)^2 / 4) = 0.99379 for A1 numbers.
    w = 100.0
    weights = (0.0,) * 11 + (w, 0.0)
    config = srb.SrbConfig(horizon=1, weights=weights, mu=0.5)
    forces = solved_forces(standing_qp(config, jnp.ones((1, 4))), 1)[0]
    gdt2 = (config.gravity * config.dt) ** 2
    mg = 12.5 * config.gravity
    expected = w * gdt2 / (w * gdt2 + config.force_weight * mg * mg / 4.0)
    np.testing.assert_allclose(forces[:, 2].sum(), expected, atol=2e-4)
    np.testing.assert_allclose(forces[:, 2], np.full(4, expected / 4.0), atol=1e-4)
    np.testing.assert_allclose(forces[:, :2], 0.0, atol=1e-4)


def test_four_symmetric_stance_feet_share_the_load():
    forces = solved_forces(standing_qp(CONFIG, jnp.ones((CONFIG.horizon, 4))), CONFIG.horizon)
    # By symmetry every step's normal force is split equally with no tangential part. The
    # first step carries more than the weight: the regulariser (1e-5 / N^2) makes the plan
    # lighten the late, barely weighted steps and push harder now (closed loop then settles
    # slightly above the reference height).
    np.testing.assert_allclose(forces[..., 2], np.repeat(forces[:, :1, 2], 4, axis=1), atol=5e-4)
    np.testing.assert_allclose(forces[..., :2], 0.0, atol=5e-4)
    assert 1.0 < float(forces[0, :, 2].sum()) < 1.5


def test_swing_feet_get_no_force():
    contacts = jnp.tile(jnp.array([1.0, 0.0, 0.0, 1.0]), (CONFIG.horizon, 1))
    forces = solved_forces(standing_qp(CONFIG, contacts), CONFIG.horizon)
    np.testing.assert_allclose(forces[:, [1, 2]], 0.0, atol=1e-4)
    # The diagonal pair {FR, RL} is symmetric about the CoM: equal normal forces.
    np.testing.assert_allclose(forces[:, 0, 2], forces[:, 3, 2], atol=5e-4)


def test_build_qp_shapes_are_fixed_and_checked():
    x0 = jnp.zeros(13)
    ref = jnp.zeros((CONFIG.horizon, 13))
    qp = srb.build_qp(CONFIG, BODY, x0, SYMMETRIC_FEET, jnp.ones((CONFIG.horizon, 4)), ref)
    assert qp.P.shape == (120, 120) and qp.A.shape == (200, 120)
    assert (CONFIG.num_variables, CONFIG.num_constraints) == (120, 200)
    with pytest.raises(ValueError, match="contacts"):
        srb.build_qp(CONFIG, BODY, x0, SYMMETRIC_FEET, jnp.ones((5, 4)), ref)


def test_config_validation():
    with pytest.raises(ValueError, match="weights"):
        srb.SrbConfig(weights=(1.0,) * 12)
    with pytest.raises(ValueError, match="fz_min"):
        srb.SrbConfig(fz_min=2.0, fz_max=1.0)


def test_build_qp_vmaps_over_a_batch():
    batch = 3
    x0 = jnp.zeros((batch, 13)).at[:, srb.GRAVITY].set(-CONFIG.gravity)
    feet = jnp.broadcast_to(SYMMETRIC_FEET, (batch, 4, 3))
    contacts = jnp.ones((batch, CONFIG.horizon, 4))
    ref = jax.vmap(lambda x: srb.reference_trajectory(CONFIG, x, jnp.zeros(3), 0.27))(x0)
    qps = jax.vmap(lambda *a: srb.build_qp(CONFIG, BODY, *a))(x0, feet, contacts, ref)
    assert qps.P.shape == (batch, 120, 120)
