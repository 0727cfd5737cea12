"""A fixed-iteration ADMM solver for small dense QPs, jittable and vmappable.

The problem (the form OSQP solves)::

    minimise    0.5 x^T P x + q^T x
    subject to  l <= A x <= u

with ``P`` [n, n] symmetric positive semi-definite, ``A`` [m, n] and bounds that may be
infinite on one side. Equality rows have ``l == u``.

The iteration is OSQP's (Stellato et al. 2020): modified Ruiz equilibration of the data, then
ADMM steps with step size ``rho`` (``rho_eq_scale`` times larger on equality rows), proximal
weight ``sigma`` and over-relaxation ``alpha``. The KKT matrix ``P + sigma I + A^T diag(rho) A``
is factored once per rho value by Cholesky; ``rho`` is adapted to the ratio of the primal and
dual residuals ``rho_updates`` times at evenly spaced, fixed iterations, each followed by one
refactorisation. Every loop has a fixed trip count and there is no data-dependent control flow,
so ``jax.vmap`` over a batch costs exactly ``iterations`` steps for every member (an interior
point method with a ``while_loop`` costs the slowest member's iteration count for all).

Convergence criteria (OSQP's, on the unscaled problem, in the infinity norm)::

    r_p = max(||A x - z||, ||z - clip(z, l, u)||) <= eps_abs + eps_rel max(||A x||, ||z||)
    r_d = ||P x + q + A^T y|| <= eps_abs + eps_rel max(||P x||, ||A^T y||, ||q||)

where ``z`` is the projection of ``A x`` onto [l, u] tracked by ADMM (the second term of r_p
only matters for crossed bounds, l > u) and ``y`` the constraint multipliers. The solver
does not stop early when they hold; it reports them in :class:`Solution` (``converged``,
``primal_residual``, ``dual_residual``). An infeasible or non-convex instance never
converges: ``converged`` is False and the iterates stay finite (non-finite values are
replaced by zeros), so a caller can fall back safely.

Every matrix product runs in full float32 (:func:`full_float32`): by default JAX computes
float32 products on recent NVIDIA GPUs in TensorFloat32 (10-bit mantissa), and with it
the solver stalls near 1e-3 residuals (on an H100: 44% of random MPC instances converged
and violations reached 2e-3, where the CPU gave 100% and 7e-6).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from jax.scipy.linalg import cho_factor, cho_solve

MATMUL_PRECISION = "highest"
"""``jax.default_matmul_precision`` of the solver's (and the MPC QP build's) products."""


def full_float32(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` with its matrix products traced at full float32 precision, on every backend."""

    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with jax.default_matmul_precision(MATMUL_PRECISION):
            return fn(*args, **kwargs)

    return wrapped


_NORM_MIN = 1e-4
_NORM_MAX = 1e4
_RHO_MIN = 1e-6
_RHO_MAX = 1e6


@dataclasses.dataclass(frozen=True)
class ADMMConfig:
    """Static settings of the ADMM solver.

    OSQP's defaults except ``iterations``, ``rho_updates`` and ``rho``, which were tuned on the
    condensed MPC QPs of :mod:`legnav_jax.control.srb` (120 variables, 200 rows): from a cold
    start they reach a constraint violation below 1e-4 (units of m g) and an objective within
    1e-4 relative of an interior-point reference.

    Attributes:
      iterations: total ADMM iterations, the same for every problem of a batch.
      rho_updates: how many times rho is adapted (and the KKT refactored) at evenly spaced
        iterations; ``iterations`` must be divisible by ``rho_updates + 1``.
      rho: initial ADMM step size on inequality rows.
      rho_eq_scale: factor on ``rho`` for equality rows (``l == u``).
      sigma: proximal weight on ``x``; keeps the KKT matrix positive definite.
      alpha: over-relaxation parameter in (0, 2).
      ruiz_iterations: modified Ruiz equilibration passes over the data (0 disables scaling).
      eps_abs: absolute tolerance of the convergence test.
      eps_rel: relative tolerance of the convergence test.
      explicit_inverse: apply the Cholesky factor as an explicit inverse (one matrix-vector
        product per iteration instead of two triangular solves). 1.4-1.7x faster on an
        H100 at batch 4,096-32,768, but less accurate in float32: on the MPC reference
        instances half do not converge in the default iterations (violation up to 3e-4),
        so it is off by default.
    """

    iterations: int = 120
    rho_updates: int = 3
    rho: float = 0.01
    rho_eq_scale: float = 1e3
    sigma: float = 1e-6
    alpha: float = 1.6
    ruiz_iterations: int = 10
    eps_abs: float = 1e-4
    eps_rel: float = 1e-4
    explicit_inverse: bool = False

    def __post_init__(self):
        if self.iterations < 1:
            raise ValueError(f"ADMMConfig.iterations must be >= 1, got {self.iterations}")
        if self.rho_updates < 0 or self.iterations % (self.rho_updates + 1):
            raise ValueError(
                f"ADMMConfig.iterations ({self.iterations}) must be divisible by "
                f"rho_updates + 1 ({self.rho_updates + 1}); change one of them"
            )
        if not 0.0 < self.alpha < 2.0:
            raise ValueError(f"ADMMConfig.alpha must lie in (0, 2), got {self.alpha}")
        if self.rho <= 0.0 or self.sigma <= 0.0 or self.rho_eq_scale <= 0.0:
            raise ValueError("ADMMConfig.rho, sigma and rho_eq_scale must be positive")
        if self.ruiz_iterations < 0:
            raise ValueError("ADMMConfig.ruiz_iterations must be >= 0")

    @property
    def iterations_per_rho(self) -> int:
        """ADMM iterations between two rho updates."""
        return self.iterations // (self.rho_updates + 1)


@struct.dataclass
class QP:
    """One dense QP ``min 0.5 x^T P x + q^T x  s.t.  l <= A x <= u``.

    Attributes:
      P: [n, n] symmetric positive semi-definite cost matrix.
      q: [n] linear cost.
      A: [m, n] constraint matrix.
      l: [m] lower bounds (may be -inf).
      u: [m] upper bounds (may be +inf); ``l == u`` marks an equality row.
    """

    P: jax.Array
    q: jax.Array
    A: jax.Array
    l: jax.Array
    u: jax.Array

    def objective(self, x: jax.Array) -> jax.Array:
        """Scalar cost 0.5 x^T P x + q^T x at ``x`` [n]."""
        return 0.5 * x @ (self.P @ x) + self.q @ x

    @full_float32
    def violation(self, x: jax.Array) -> jax.Array:
        """Scalar largest constraint violation max(l - A x, A x - u, 0) at ``x`` [n]."""
        ax = self.A @ x
        return jnp.max(jnp.maximum(jnp.maximum(self.l - ax, ax - self.u), 0.0))


@struct.dataclass
class WarmStart:
    """ADMM iterates to start from, in the units of the unscaled problem.

    Attributes:
      x: [n] primal variables.
      z: [m] constraint values (the projection of ``A x`` onto the bounds).
      y: [m] constraint multipliers.
    """

    x: jax.Array
    z: jax.Array
    y: jax.Array

    @classmethod
    def zeros(cls, n: int, m: int) -> WarmStart:
        """A cold start for a QP with ``n`` variables and ``m`` rows."""
        return cls(
            x=jnp.zeros(n, jnp.float32), z=jnp.zeros(m, jnp.float32), y=jnp.zeros(m, jnp.float32)
        )


@struct.dataclass
class Solution:
    """Result of :func:`solve`.

    Attributes:
      x: [n] primal solution.
      z: [m] projected constraint values (feed back as a warm start).
      y: [m] constraint multipliers (feed back as a warm start).
      primal_residual: scalar max(||A x - z||_inf, bound violation of z).
      dual_residual: scalar ||P x + q + A^T y||_inf.
      converged: scalar bool, both residuals within the tolerances of :class:`ADMMConfig`.
      finite: scalar bool, False if any iterate became non-finite (the iterates were then
        zeroed and ADMM went on from zero).
    """

    x: jax.Array
    z: jax.Array
    y: jax.Array
    primal_residual: jax.Array
    dual_residual: jax.Array
    converged: jax.Array
    finite: jax.Array

    @property
    def warm_start(self) -> WarmStart:
        """This solution as the next solve's warm start."""
        return WarmStart(x=self.x, z=self.z, y=self.y)


@struct.dataclass
class _Scaled:
    """The equilibrated problem. ``A`` stays unscaled (it may be shared by a whole batch, so
    products with it are matrix-matrix products under vmap); the scaled constraint matrix
    is diag(e) A diag(d), applied through :meth:`ax` and :meth:`aty`. Variables x = d x_s,
    rows scaled by e, cost scaled by c."""

    P: jax.Array
    q: jax.Array
    A: jax.Array
    l: jax.Array
    u: jax.Array
    d: jax.Array
    e: jax.Array
    c: jax.Array

    def ax(self, x: jax.Array) -> jax.Array:
        return self.e * (self.A @ (self.d * x))

    def aty(self, y: jax.Array) -> jax.Array:
        return self.d * (self.A.T @ (self.e * y))


@struct.dataclass
class _Iterate:
    x: jax.Array
    z: jax.Array
    y: jax.Array


def _safe_inv_norm(v: jax.Array) -> jax.Array:
    """1 / sqrt(v) with OSQP's guard: norms outside [_NORM_MIN, _NORM_MAX] count as 1."""
    v = jnp.where((v < _NORM_MIN) | (v > _NORM_MAX) | ~jnp.isfinite(v), 1.0, v)
    return 1.0 / jnp.sqrt(v)


def _equilibrate(qp: QP, passes: int) -> _Scaled:
    """Modified Ruiz equilibration (OSQP, Algorithm 2), a fixed number of passes."""
    n, m = qp.q.shape[0], qp.l.shape[0]
    abs_a = jnp.abs(qp.A)

    def one_pass(carry, _):
        p, d, e = carry
        a_col = d * jnp.max(abs_a * e[:, None], axis=0)
        a_row = e * jnp.max(abs_a * d[None, :], axis=1)
        dt = _safe_inv_norm(jnp.maximum(jnp.max(jnp.abs(p), axis=0), a_col))
        et = _safe_inv_norm(a_row)
        return (dt[:, None] * p * dt[None, :], d * dt, e * et), None

    init = (qp.P, jnp.ones(n, qp.q.dtype), jnp.ones(m, qp.q.dtype))
    (p, d, e), _ = jax.lax.scan(one_pass, init, None, length=passes)
    q = d * qp.q
    cost_norm = jnp.maximum(jnp.mean(jnp.max(jnp.abs(p), axis=0)), jnp.max(jnp.abs(q)))
    c = _safe_inv_norm(cost_norm) ** 2 if passes > 0 else jnp.ones((), qp.q.dtype)
    return _Scaled(P=c * p, q=c * q, A=qp.A, l=e * qp.l, u=e * qp.u, d=d, e=e, c=c)


def _rho_vector(rho: jax.Array, sqp: _Scaled, config: ADMMConfig) -> jax.Array:
    """[m] per-row step sizes: larger on equality rows, as OSQP does."""
    return jnp.where(sqp.l == sqp.u, config.rho_eq_scale * rho, rho)


def _factor(sqp: _Scaled, rho_vec: jax.Array, config: ADMMConfig):
    n = sqp.q.shape[0]
    w = rho_vec * sqp.e * sqp.e
    ata = sqp.d[:, None] * (sqp.A.T @ (w[:, None] * sqp.A)) * sqp.d[None, :]
    kkt = sqp.P + config.sigma * jnp.eye(n, dtype=sqp.P.dtype) + ata
    factor = cho_factor(kkt, lower=True)
    if config.explicit_inverse:
        return cho_solve(factor, jnp.eye(n, dtype=sqp.P.dtype))
    return factor


def _kkt_solve(factor, rhs: jax.Array, config: ADMMConfig) -> jax.Array:
    if config.explicit_inverse:
        return factor @ rhs
    return cho_solve(factor, rhs)


def _admm_step(
    sqp: _Scaled, factor, rho_vec: jax.Array, config: ADMMConfig, it: _Iterate
) -> _Iterate:
    rhs = config.sigma * it.x - sqp.q + sqp.aty(rho_vec * it.z - it.y)
    x_tilde = _kkt_solve(factor, rhs, config)
    z_tilde = sqp.ax(x_tilde)
    x = config.alpha * x_tilde + (1.0 - config.alpha) * it.x
    z_relaxed = config.alpha * z_tilde + (1.0 - config.alpha) * it.z
    z = jnp.clip(z_relaxed + it.y / rho_vec, sqp.l, sqp.u)
    y = it.y + rho_vec * (z_relaxed - z)
    return _Iterate(x=x, z=z, y=y)


def _residuals(
    p: jax.Array,
    q: jax.Array,
    lower: jax.Array,
    upper: jax.Array,
    ax: jax.Array,
    aty: jax.Array,
    it: _Iterate,
):
    """Primal/dual residuals and their normalisers (infinity norms)."""
    px = p @ it.x
    outside = jnp.maximum(jnp.maximum(lower - it.z, it.z - upper), 0.0)
    prim = jnp.maximum(jnp.max(jnp.abs(ax - it.z)), jnp.max(outside))
    dual = jnp.max(jnp.abs(px + q + aty))
    prim_norm = jnp.maximum(jnp.max(jnp.abs(ax)), jnp.max(jnp.abs(it.z)))
    dual_norm = jnp.maximum(
        jnp.maximum(jnp.max(jnp.abs(px)), jnp.max(jnp.abs(aty))), jnp.max(jnp.abs(q))
    )
    return prim, dual, prim_norm, dual_norm


def _within_tolerances(
    config: ADMMConfig, prim: jax.Array, dual: jax.Array, prim_norm: jax.Array, dual_norm: jax.Array
) -> jax.Array:
    """Both residuals meet the convergence test of :class:`ADMMConfig` (module docstring)."""
    return (prim <= config.eps_abs + config.eps_rel * prim_norm) & (
        dual <= config.eps_abs + config.eps_rel * dual_norm
    )


def _adapt_rho(rho: jax.Array, sqp: _Scaled, it: _Iterate, config: ADMMConfig) -> jax.Array:
    """OSQP's rho update from the scaled residuals, with two guards for a solver that does
    not stop: rho is held once both residuals meet the tolerances (OSQP would have stopped),
    and a residual counts as at least float32 rounding (eps) of its normaliser.

    Without them, residuals at rounding level, often exactly zero, move rho arbitrarily: a
    zero primal residual sent it to ``_RHO_MIN``, and the 2-variable QP of the tests drifted
    from an exact solution to a 3e-4 violation (not converged) in the next segment.
    """
    prim, dual, prim_norm, dual_norm = _residuals(
        sqp.P, sqp.q, sqp.l, sqp.u, sqp.ax(it.x), sqp.aty(it.y), it
    )
    met = _within_tolerances(config, prim, dual, prim_norm, dual_norm)
    # A residual below float32 rounding of its normaliser is rounding, whatever its value.
    floor = jnp.finfo(prim.dtype).eps
    prim, dual = jnp.maximum(prim, floor * prim_norm), jnp.maximum(dual, floor * dual_norm)
    ratio = (prim / (prim_norm + 1e-10)) / (dual / (dual_norm + 1e-10) + 1e-10)
    new = rho * jnp.sqrt(ratio)
    new = jnp.where(jnp.isfinite(new), new, rho)
    return jnp.where(met, rho, jnp.clip(new, _RHO_MIN, _RHO_MAX))


def _finite(it: _Iterate) -> tuple[_Iterate, jax.Array]:
    ok = jnp.all(jnp.isfinite(it.x)) & jnp.all(jnp.isfinite(it.z)) & jnp.all(jnp.isfinite(it.y))
    zero = jax.tree_util.tree_map(jnp.zeros_like, it)
    return jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), it, zero), ok


def _check(qp: QP) -> None:
    n, m = qp.q.shape[-1], qp.l.shape[-1]
    expected = {"P": (n, n), "A": (m, n), "u": (m,)}
    for name, shape in expected.items():
        got = getattr(qp, name).shape[-len(shape) :]
        if got != shape:
            raise ValueError(
                f"QP.{name} has trailing shape {got}, expected {shape} for n={n} variables and "
                f"m={m} rows (q is [n], l and u are [m]); vmap over a leading batch axis"
            )


@full_float32
def solve(config: ADMMConfig, qp: QP, warm: WarmStart | None = None) -> Solution:
    """Solves one QP with a fixed number of ADMM iterations; ``jax.vmap`` it for a batch.

    Args:
      config: static solver settings.
      qp: the problem, float32; ``P`` [n, n], ``q`` [n], ``A`` [m, n], ``l``/``u`` [m].
      warm: iterates to start from (unscaled units); ``None`` starts from zeros.

    Returns:
      The final iterate with its residuals and the ``converged`` flag (module docstring).

    Raises:
      ValueError: the arrays' shapes do not fit together.
    """
    _check(qp)
    n, m = qp.q.shape[0], qp.l.shape[0]
    warm = WarmStart.zeros(n, m) if warm is None else warm
    sqp = _equilibrate(qp, config.ruiz_iterations)
    it = _Iterate(x=warm.x / sqp.d, z=sqp.e * warm.z, y=sqp.c * warm.y / sqp.e)
    it, finite = _finite(it)

    def segment(carry, _):
        it, rho, finite = carry
        rho_vec = _rho_vector(rho, sqp, config)
        factor = _factor(sqp, rho_vec, config)

        def body(it, _):
            return _admm_step(sqp, factor, rho_vec, config, it), None

        it, _ = jax.lax.scan(body, it, None, length=config.iterations_per_rho)
        it, ok = _finite(it)
        return (it, _adapt_rho(rho, sqp, it, config), finite & ok), None

    rho0 = jnp.asarray(config.rho, qp.q.dtype)
    (it, _, finite), _ = jax.lax.scan(
        segment, (it, rho0, finite), None, length=config.rho_updates + 1
    )
    it, ok = _finite(_Iterate(x=sqp.d * it.x, z=it.z / sqp.e, y=sqp.e * it.y / sqp.c))
    ok = ok & finite
    prim, dual, prim_norm, dual_norm = _residuals(
        qp.P, qp.q, qp.l, qp.u, qp.A @ it.x, qp.A.T @ it.y, it
    )
    converged = ok & _within_tolerances(config, prim, dual, prim_norm, dual_norm)
    return Solution(
        x=it.x,
        z=it.z,
        y=it.y,
        primal_residual=prim,
        dual_residual=dual,
        converged=converged,
        finite=ok,
    )


@full_float32
def solve_batch(config: ADMMConfig, qp: QP, warm: WarmStart | None = None) -> Solution:
    """:func:`solve` vmapped over a leading batch axis of ``qp`` (and ``warm``).

    ``qp.A`` may be [m, n], shared by the whole batch (products with it then become
    matrix-matrix products), or [B, m, n]. Every other field carries the batch axis B.
    """
    shared_a = qp.A.ndim == 2
    axes = QP(P=0, q=0, A=None if shared_a else 0, l=0, u=0)
    if warm is None:
        return jax.vmap(lambda p: solve(config, p), in_axes=(axes,))(qp)
    return jax.vmap(lambda p, w: solve(config, p, w), in_axes=(axes, 0))(qp, warm)
