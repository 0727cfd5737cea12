"""The batched ADMM QP solver against an interior-point reference on real MPC instances."""

import clarabel
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import sparse

from legnav_jax.control import qp as qp_lib
from legnav_jax.control import srb

CONFIG = srb.SrbConfig(mu=0.5)
# A1-like mass properties (DESIGN.md robot table: total mass, trunk inertia doubled for legs).
BODY = srb.Body(mass=jnp.float32(12.5), inertia=jnp.diag(jnp.array([0.032, 0.076, 0.092])))
HIP = np.array([[0.18, -0.13], [0.18, 0.13], [-0.18, -0.13], [-0.18, 0.13]])


def mpc_instance(seed: int) -> qp_lib.QP:
    """A random but realistic MPC QP: perturbed trunk state, feet near the hips, a trot
    schedule at a random phase (with random extra stance feet), a random velocity command."""
    r = np.random.default_rng(seed)
    x0 = srb.make_state(
        jnp.asarray(r.normal(0.0, 0.1, 3)),
        jnp.asarray([0.0, 0.0, 0.27 + r.normal(0.0, 0.02)]),
        jnp.asarray(r.normal(0.0, 0.3, 3)),
        jnp.asarray(r.normal(0.0, 0.3, 3)),
        CONFIG.gravity,
    )
    feet = np.concatenate([HIP, np.full((4, 1), -0.27)], axis=1) + r.normal(0.0, 0.03, (4, 3))
    phase = (np.arange(CONFIG.horizon) + r.integers(0, 12)) % 12 < 7
    extra = r.random((CONFIG.horizon, 4)) < 0.2
    pair_a = np.array([True, False, False, True])
    contacts = np.where(pair_a, phase[:, None], ~phase[:, None]) | extra
    v_cmd = jnp.asarray(r.uniform(-0.3, 0.3, 3))
    x_ref = srb.reference_trajectory(CONFIG, x0, v_cmd, jnp.float32(0.27))
    return srb.build_qp(
        CONFIG, BODY, x0, jnp.asarray(feet, jnp.float32), jnp.asarray(contacts), x_ref
    )


def reference_solution(qp: qp_lib.QP) -> np.ndarray:
    """Clarabel (interior point, float64) on the same QP: A x + s = b, s >= 0."""
    p, q, a = (np.asarray(v, np.float64) for v in (qp.P, qp.q, qp.A))
    lower, upper = np.asarray(qp.l, np.float64), np.asarray(qp.u, np.float64)
    fu, fl = np.isfinite(upper), np.isfinite(lower)
    a_cone = sparse.csc_matrix(np.vstack([a[fu], -a[fl]]))
    b = np.concatenate([upper[fu], -lower[fl]])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix(np.triu(p)), q, a_cone, b, [clarabel.NonnegativeConeT(b.size)], settings
    )
    sol = solver.solve()
    assert str(sol.status) == "Solved"
    return np.asarray(sol.x)


def objective64(qp: qp_lib.QP, x: np.ndarray) -> float:
    p, q = np.asarray(qp.P, np.float64), np.asarray(qp.q, np.float64)
    x = np.asarray(x, np.float64)
    return float(0.5 * x @ p @ x + q @ x)


def stack(qps):
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *qps)


@pytest.fixture(scope="module")
def instances():
    return [mpc_instance(seed) for seed in range(12)]


@pytest.fixture(scope="module")
def solve_default():
    config = qp_lib.ADMMConfig()
    return jax.jit(lambda qp: qp_lib.solve_batch(config, qp))


def test_matches_interior_point_reference_on_mpc_instances(instances, solve_default):
    batch = stack(instances).replace(A=instances[0].A)  # A is the same for every instance
    sol = solve_default(batch)
    assert bool(jnp.all(sol.converged))
    for i, qp in enumerate(instances):
        x_ref = reference_solution(qp)
        x = np.asarray(sol.x[i])
        assert float(qp.violation(sol.x[i])) < 1e-4
        f, f_ref = objective64(qp, x), objective64(qp, x_ref)
        assert abs(f - f_ref) <= 1e-3 * abs(f_ref)


def test_shared_and_batched_constraint_matrix_agree(instances, solve_default):
    batch = stack(instances[:3])
    shared = solve_default(batch.replace(A=instances[0].A))
    per_member = solve_default(batch)
    np.testing.assert_allclose(shared.x, per_member.x, atol=1e-5)


def test_warm_start_improves_on_cold_start(instances):
    config = qp_lib.ADMMConfig(iterations=20, rho_updates=1)
    solve = jax.jit(lambda qp, w: qp_lib.solve(config, qp, w))
    qp = instances[0]
    cold = solve(qp, qp_lib.WarmStart.zeros(qp.q.shape[0], qp.l.shape[0]))
    warm = solve(qp, cold.warm_start)
    assert float(warm.primal_residual) < float(cold.primal_residual)
    assert float(qp.violation(warm.x)) < float(qp.violation(cold.x))


def test_infeasible_instance_is_flagged_and_finite(instances):
    qp = instances[1]
    # The first foot's normal force must lie in [1, 0]: no solution exists.
    fz_row = srb.ROWS_PER_FOOT - 1
    qp = qp.replace(l=qp.l.at[fz_row].set(1.0), u=qp.u.at[fz_row].set(0.0))
    sol = jax.jit(lambda p: qp_lib.solve(qp_lib.ADMMConfig(), p))(qp)
    assert not bool(sol.converged)
    assert bool(jnp.all(jnp.isfinite(sol.x)))


def test_unbounded_and_nan_instances_are_flagged_and_finite():
    n, m = 4, 2
    # An LP unbounded below in x_3 and x_4 (no rows touch them).
    unbounded = qp_lib.QP(
        P=jnp.zeros((n, n)), q=jnp.ones(n), A=jnp.eye(m, n), l=-jnp.ones(m), u=jnp.ones(m)
    )
    with_nan = unbounded.replace(P=jnp.eye(n), q=jnp.full(n, jnp.nan))
    solve = jax.jit(lambda p: qp_lib.solve(qp_lib.ADMMConfig(), p))
    for qp in (unbounded, with_nan):
        sol = solve(qp)
        assert not bool(sol.converged)
        assert bool(jnp.all(jnp.isfinite(sol.x)))
    assert not bool(solve(with_nan).finite)


def box_qp() -> qp_lib.QP:
    """min 0.5 |x|^2 - (2, -0.5) x  s.t. x_1 <= 1, x_1 + x_2 = 0.

    Unconstrained optimum (2, -0.5); with x_2 = -x_1 the cost is x_1^2 - 2.5 x_1, minimised
    at x_1 = 1.25, which the first row clips to x = (1, -1), with multipliers y = (0.5, 0.5).
    """
    return qp_lib.QP(
        P=jnp.eye(2),
        q=jnp.array([-2.0, 0.5]),
        A=jnp.array([[1.0, 0.0], [1.0, 1.0]]),
        l=jnp.array([-jnp.inf, 0.0]),
        u=jnp.array([1.0, 0.0]),
    )


def test_small_box_qp_solution_by_hand():
    qp = box_qp()
    sol = qp_lib.solve(qp_lib.ADMMConfig(), qp)
    np.testing.assert_allclose(sol.x, [1.0, -1.0], atol=1e-4)
    assert bool(sol.converged)


def test_rho_is_held_at_convergence_and_rounding_level_residuals_do_not_collapse_it():
    # The box QP, scaled as the solver scales it, at its solution and without multipliers.
    qp = box_qp()
    config = qp_lib.ADMMConfig()
    sqp = qp_lib._equilibrate(qp, config.ruiz_iterations)
    x = jnp.array([1.0, -1.0]) / sqp.d
    z = sqp.ax(x)
    rho = jnp.float32(0.3)
    exact = qp_lib._Iterate(x=x, z=z, y=sqp.c * jnp.array([0.5, 0.5]) / sqp.e)
    assert float(qp_lib._adapt_rho(rho, sqp, exact, config)) == pytest.approx(0.3)
    # Primal residual exactly zero, dual residual of order one: rho must fall (the dual
    # side lags), but by the rounding-level ratio, not to the clip at _RHO_MIN.
    no_multipliers = exact.replace(y=jnp.zeros(2))
    new = float(qp_lib._adapt_rho(rho, sqp, no_multipliers, config))
    assert qp_lib._RHO_MIN < new < 0.3 * 1e-2


def test_bad_input_raises():
    with pytest.raises(ValueError, match="divisible"):
        qp_lib.ADMMConfig(iterations=10, rho_updates=3)
    with pytest.raises(ValueError, match="alpha"):
        qp_lib.ADMMConfig(alpha=2.5)
    qp = qp_lib.QP(P=jnp.eye(3), q=jnp.zeros(3), A=jnp.eye(2, 4), l=jnp.zeros(2), u=jnp.ones(2))
    with pytest.raises(ValueError, match="QP.P|QP.A"):
        qp_lib.solve(qp_lib.ADMMConfig(), qp)


def _dot_precisions(jaxpr):
    """The precision of every dot_general in a jaxpr, sub-jaxprs (scan bodies) included."""
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "dot_general":
            yield eqn.params["precision"]
        for value in eqn.params.values():
            for sub in value if isinstance(value, (list, tuple)) else [value]:
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    yield from _dot_precisions(inner)


def test_solver_and_qp_build_products_run_in_full_float32(instances):
    # GPUs compute float32 products in TF32 unless told otherwise, which stalls ADMM near
    # 1e-3 residuals; on the CPU both are the same, so the trace itself is checked, under
    # an ambient TF32 setting (conftest.py sets "highest" for the whole suite).
    highest = (jax.lax.Precision.HIGHEST, jax.lax.Precision.HIGHEST)
    qp = instances[0]
    x0 = srb.make_state(
        jnp.zeros(3), jnp.array([0.0, 0.0, 0.27]), jnp.zeros(3), jnp.zeros(3), CONFIG.gravity
    )
    feet = jnp.asarray(np.concatenate([HIP, np.full((4, 1), -0.27)], axis=1), jnp.float32)
    config = qp_lib.ADMMConfig(iterations=8, rho_updates=1)
    ambient = jax.default_matmul_precision("tensorfloat32")
    with ambient:
        traced = {
            "solve": jax.make_jaxpr(lambda q: qp_lib.solve(config, q))(qp),
            "solve_batch": jax.make_jaxpr(lambda q: qp_lib.solve_batch(config, q))(stack([qp, qp])),
            "violation": jax.make_jaxpr(lambda q: q.violation(q.q))(qp),
            "build_qp": jax.make_jaxpr(
                lambda x: srb.build_qp(
                    CONFIG,
                    BODY,
                    x,
                    feet,
                    jnp.ones((CONFIG.horizon, 4)),
                    jnp.tile(x, (CONFIG.horizon, 1)),
                )
            )(x0),
        }
        # The walker does see the ambient precision elsewhere.
        plain = list(_dot_precisions(jax.make_jaxpr(lambda q: q.A @ q.q)(qp).jaxpr))
    for name, jaxpr in traced.items():
        precisions = list(_dot_precisions(jaxpr.jaxpr))
        assert precisions, f"{name}: no matrix products found"
        assert all(p == highest for p in precisions), (name, set(map(str, precisions)))
    assert len(plain) == 1 and plain[0] != highest
