"""``python -m legnav_jax.bench mpc``: convex-MPC QP solves/s and controller steps/s.

For every batch size it times, on random but realistic instances of one robot:

- ``qp``: the batched ADMM solve alone (QPs built beforehand), for the Cholesky-solve and
  the explicit-inverse variants of :class:`legnav_jax.control.qp.ADMMConfig`;
- ``build_and_solve``: building the condensed QP from SRB states plus the solve;
- ``controller``: one full ``Mpc.act`` (state from ``mjx.Data``, QP build, solve, stance
  torques, Raibert swing legs), i.e. full MPC solves per second, at the controller's
  iteration budget (:data:`legnav_jax.control.mpc.WARM_SOLVER` unless overridden). As in
  closed loop, the timed tick is warm-started: every robot first walks ``warmup_ticks``
  ticks in MJX under a random command after a random push, and the tick after them is
  timed (``converged``); ``converged_cold`` is the same tick from the controller's
  initial state;
- ``jaxopt`` (``--compare-jaxopt``): jaxopt's BoxOSQP (a ``while_loop`` ADMM) on the same
  QPs, to the same tolerance.

Each entry holds the compile time (compile plus first run), the median run time, the rate
and the solution quality (fraction converged, largest constraint violation in units of
m g, objective gap to the reference variant). Example on one GPU::

    python -m legnav_jax.bench mpc --robot a1 --batch-sizes 1024,4096,16384
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from legnav_jax import robot_model
from legnav_jax.bench.common import time_compiled, write_result
from legnav_jax.control import mpc, srb
from legnav_jax.control import qp as qp_lib
from legnav_jax.envs import command_rollout, dynamic


@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """Command-line settings of the MPC benchmark.

    Attributes:
      robot: robot whose MPC problem and model are used.
      batch_sizes: comma-separated batch sizes.
      iterations: ADMM iterations per cold-started solve (``qp``, ``build_and_solve``).
      rho_updates: rho adaptations (KKT refactorisations) per cold-started solve.
      controller_iterations: ADMM iterations per controller tick (warm-started).
      controller_rho_updates: rho adaptations per controller tick.
      warmup_ticks: closed-loop controller ticks before the timed one.
      repeats: timed runs per entry (the median is reported).
      seed: PRNG seed of the random instances.
      compare_jaxopt: also time jaxopt's BoxOSQP on the QPs.
      jaxopt_maxiter: iteration cap of BoxOSQP.
      skip_controller: time only the QP parts (no MJX model needed at run time).
      explicit_inverse: ``build_and_solve`` and ``controller`` use the explicit-inverse
        solve instead of the default triangular solves (the ``qp`` entries time both).
      out: JSON path; empty writes to experiments/results/.
    """

    robot: str = "a1"
    batch_sizes: str = "1024,4096,16384"
    iterations: int = qp_lib.ADMMConfig.iterations
    rho_updates: int = qp_lib.ADMMConfig.rho_updates
    controller_iterations: int = mpc.WARM_SOLVER.iterations
    controller_rho_updates: int = mpc.WARM_SOLVER.rho_updates
    warmup_ticks: int = 10
    repeats: int = 3
    seed: int = 0
    compare_jaxopt: bool = False
    jaxopt_maxiter: int = 4000
    skip_controller: bool = False
    explicit_inverse: bool = False
    out: str = ""

    def __post_init__(self):
        if self.repeats < 1:
            raise ValueError(f"--repeats must be >= 1, got {self.repeats}")
        if self.warmup_ticks < 1:
            raise ValueError(f"--warmup-ticks must be >= 1, got {self.warmup_ticks}")
        qp_lib.ADMMConfig(iterations=self.iterations, rho_updates=self.rho_updates)
        qp_lib.ADMMConfig(
            iterations=self.controller_iterations, rho_updates=self.controller_rho_updates
        )
        _ = self.sizes

    @property
    def sizes(self) -> list[int]:
        """The batch sizes as integers."""
        try:
            sizes = [int(s) for s in self.batch_sizes.split(",") if s.strip()]
        except ValueError as e:
            raise ValueError(
                f"--batch-sizes needs comma-separated integers, got {self.batch_sizes!r}"
            ) from e
        if not sizes or min(sizes) < 1:
            raise ValueError(f"--batch-sizes needs positive integers, got {self.batch_sizes!r}")
        return sizes


@jax.tree_util.register_dataclass
@dataclasses.dataclass
class Instances:
    """A batch of MPC inputs: x0 [B, 13], feet [B, 4, 3], contacts [B, N, 4], x_ref [B, N, 13]."""

    x0: jax.Array
    feet: jax.Array
    contacts: jax.Array
    x_ref: jax.Array


def random_instances(
    key: jax.Array, config: srb.SrbConfig, hips: jax.Array, height: float, speed: float, batch: int
) -> Instances:
    """Perturbed trunk states, feet near the hips, a trot at a random phase with random
    extra stance feet, and random commands up to ``speed`` (m/s, rad/s)."""
    k = jax.random.split(key, 8)
    normal = jax.random.normal
    rpy = 0.1 * normal(k[0], (batch, 3))
    pos = jnp.stack(
        [jnp.zeros(batch), jnp.zeros(batch), height + 0.02 * normal(k[1], (batch,))], -1
    )
    omega = 0.3 * normal(k[2], (batch, 3))
    vel = 0.3 * normal(k[3], (batch, 3))
    x0 = jax.vmap(lambda a, b, c, d: srb.make_state(a, b, c, d, config.gravity))(
        rpy, pos, omega, vel
    )
    feet = hips.at[:, 2].set(-height) + 0.03 * normal(k[4], (batch, 4, 3))
    offset = jax.random.randint(k[5], (batch, 1), 0, 12)
    phase = (jnp.arange(config.horizon)[None, :] + offset) % 12 < 7  # [B, N]
    pair = jnp.array([True, False, False, True])
    trot = jnp.where(pair, phase[..., None], ~phase[..., None])
    contacts = trot | (jax.random.uniform(k[6], (batch, config.horizon, 4)) < 0.2)
    v_cmd = jax.random.uniform(k[7], (batch, 3), minval=-speed, maxval=speed)
    x_ref = jax.vmap(lambda x, v: srb.reference_trajectory(config, x, v, height))(x0, v_cmd)
    return Instances(x0=x0, feet=feet, contacts=contacts.astype(jnp.float32), x_ref=x_ref)


def build_batch(config: srb.SrbConfig, body: srb.Body, inst: Instances) -> qp_lib.QP:
    """The batch's QPs; the constraint matrix (the same for all) stays unbatched."""
    qps = jax.vmap(lambda x0, f, c, r: srb.build_qp(config, body, x0, f, c, r))(
        inst.x0, inst.feet, inst.contacts, inst.x_ref
    )
    return qps.replace(A=srb.constraint_matrix(config))


def _quality(qps: qp_lib.QP, x: jax.Array, x_ref: jax.Array | None) -> dict[str, float]:
    per = jax.vmap(
        lambda p, xi: (p.violation(xi), p.objective(xi)),
        in_axes=(qp_lib.QP(P=0, q=0, A=None, l=0, u=0), 0),
    )
    violation, objective = per(qps, x)
    out = {"max_violation": float(jnp.max(violation))}
    if x_ref is not None:
        _, ref_obj = per(qps, x_ref)
        gap = jnp.abs(objective - ref_obj) / jnp.maximum(jnp.abs(ref_obj), 1e-9)
        out["max_rel_objective_gap"] = float(jnp.max(gap))
    return out


def _entry(batch: int, compile_s: float, run_s: float, **extra: Any) -> dict[str, Any]:
    return {"batch": batch, "compile_s": compile_s, "run_s": run_s, "per_s": batch / run_s, **extra}


def bench_qp(
    cfg: BenchConfig,
    problem: srb.SrbConfig,
    body: srb.Body,
    hips: jax.Array,
    height: float,
    speed: float,
    batch: int,
) -> dict[str, Any]:
    key = jax.random.PRNGKey(cfg.seed)
    inst = jax.jit(random_instances, static_argnums=(1, 3, 4, 5))(
        key, problem, hips, height, speed, batch
    )
    qps = jax.jit(lambda i: build_batch(problem, body, i))(inst)
    results: dict[str, Any] = {}
    reference = None
    for name, explicit in (("qp_cholesky", False), ("qp_explicit_inverse", True)):
        solver = qp_lib.ADMMConfig(
            iterations=cfg.iterations, rho_updates=cfg.rho_updates, explicit_inverse=explicit
        )
        solve = jax.jit(lambda q, s=solver: qp_lib.solve_batch(s, q))
        compile_s, run_s = time_compiled(solve, qps, repeats=cfg.repeats)
        sol = solve(qps)
        reference = sol.x if reference is None else reference
        results[name] = _entry(
            batch,
            compile_s,
            run_s,
            converged=float(jnp.mean(sol.converged)),
            **_quality(qps, sol.x, None),
        )

    solver = qp_lib.ADMMConfig(
        iterations=cfg.iterations,
        rho_updates=cfg.rho_updates,
        explicit_inverse=cfg.explicit_inverse,
    )
    build_solve = jax.jit(lambda i: qp_lib.solve_batch(solver, build_batch(problem, body, i)).x)
    compile_s, run_s = time_compiled(build_solve, inst, repeats=cfg.repeats)
    results["build_and_solve"] = _entry(batch, compile_s, run_s)

    if cfg.compare_jaxopt:
        results["jaxopt_boxosqp"] = bench_jaxopt(cfg, qps, reference, batch)
    return results


def bench_jaxopt(
    cfg: BenchConfig, qps: qp_lib.QP, reference: jax.Array, batch: int
) -> dict[str, Any]:
    """jaxopt's BoxOSQP (dense LU linear solves, OSQP's adaptive rho, while_loop)."""
    from jaxopt import BoxOSQP  # optional dependency of the comparison only

    solver = BoxOSQP(eq_qp_solve="lu", tol=1e-4, maxiter=cfg.jaxopt_maxiter, jit=True)

    def one(p, q, lower, upper):
        out = solver.run(params_obj=(p, q), params_eq=qps.A, params_ineq=(lower, upper))
        return out.params.primal[0], out.state.iter_num

    run = jax.jit(jax.vmap(one))
    compile_s, run_s = time_compiled(run, qps.P, qps.q, qps.l, qps.u, repeats=cfg.repeats)
    x, iters = run(qps.P, qps.q, qps.l, qps.u)
    return _entry(
        batch,
        compile_s,
        run_s,
        mean_iterations=float(jnp.mean(iters)),
        max_iterations=int(jnp.max(iters)),
        **_quality(qps, x, reference),
    )


def bench_controller(
    cfg: BenchConfig, controller: mpc.Mpc, speed: float, batch: int
) -> dict[str, Any]:
    """Full MPC ticks (``Mpc.act``), warm-started after a closed-loop walk (module docstring)."""
    backend = dynamic.make(
        controller.robot,
        controller,
        dynamic.DynamicConfig(nav_dt=cfg.warmup_ticks * controller.control_dt, walls=False),
    )
    params = backend.default_params()
    boxes = command_rollout.flat_ground_boxes()
    k_push, k_cmd = jax.random.split(jax.random.PRNGKey(cfg.seed + 1))
    pushes = 0.2 * jax.random.normal(k_push, (batch, 6))
    v_cmd = jax.random.uniform(k_cmd, (batch, 3), minval=-speed, maxval=speed)

    def walk(push, v):
        state = command_rollout.batched_start(backend, params, boxes, batch)
        state = state.replace(data=state.data.replace(qvel=state.data.qvel.at[:, :6].add(push)))
        state, _ = command_rollout.batched_move(backend, params)(state, v)
        return state.data, state.controller, state.command

    data, cstate, command = jax.jit(walk)(pushes, v_cmd)
    act = jax.jit(jax.vmap(lambda s, d, v: controller.act(params.controller, s, d, v)))
    compile_s, run_s = time_compiled(act, cstate, data, command, repeats=cfg.repeats)
    state, joint = act(cstate, data, command)
    cold = jax.vmap(lambda _: controller.init(params.controller))(jnp.arange(batch))
    cold_state, _ = act(cold, data, command)
    return _entry(
        batch,
        compile_s,
        run_s,
        iterations=controller.solver.iterations,
        converged=float(jnp.mean(state.converged)),
        converged_cold=float(jnp.mean(cold_state.converged)),
        finite_torques=bool(jnp.all(jnp.isfinite(joint.tau_ff))),
    )


def _summary(entry: dict[str, Any]) -> str:
    text = f"{entry['per_s']:.3g}/s"
    return text + (f" ({entry['converged']:.1%} converged)" if "converged" in entry else "")


def run(cfg: BenchConfig, on_row: Callable[[dict[str, Any]], Any] | None = None) -> dict[str, Any]:
    """All entries for every batch size; returns the JSON payload.

    ``on_row`` gets the payload so far after every batch size (``main`` writes it, so a
    run cut short keeps the sizes it finished).
    """
    controller = mpc.make(
        cfg.robot,
        solver=qp_lib.ADMMConfig(
            iterations=cfg.controller_iterations,
            rho_updates=cfg.controller_rho_updates,
            explicit_inverse=cfg.explicit_inverse,
        ),
    )
    params = controller.default_params()
    leg = controller.leg
    hips = (
        jnp.asarray(leg.hip_positions())
        .at[:, 1]
        .add(jnp.asarray(robot_model.LEG_SIDE) * leg.abduction_offset)
    )
    height = float(params.body_height)
    speed = 0.5
    rows: list[dict[str, Any]] = []
    payload = {
        "config": dataclasses.asdict(cfg),
        "problem": {
            "variables": controller.problem.num_variables,
            "constraints": controller.problem.num_constraints,
        },
        "results": rows,
    }
    for batch in cfg.sizes:
        row = bench_qp(cfg, controller.problem, params.body, hips, height, speed, batch)
        if not cfg.skip_controller:
            row["controller"] = bench_controller(cfg, controller, speed, batch)
        rows.append(row)
        summary = ", ".join(f"{k} {_summary(v)}" for k, v in row.items())
        print(f"batch {batch}: {summary}", flush=True)
        if on_row is not None:
            on_row(payload)
    return payload


def _parse(argv: list[str] | None) -> BenchConfig:
    parser = argparse.ArgumentParser(
        prog="python -m legnav_jax.bench mpc", description=__doc__.split("\n\n")[0]
    )
    for f in dataclasses.fields(BenchConfig):
        flag = "--" + f.name.replace("_", "-")
        if isinstance(f.default, bool):
            parser.add_argument(flag, action="store_true", default=f.default)
        else:
            parser.add_argument(flag, type=type(f.default), default=f.default)
    return BenchConfig(**vars(parser.parse_args(argv)))


def main(argv: list[str] | None = None) -> None:
    cfg = _parse(argv)
    paths = []
    run(cfg, on_row=lambda payload: paths.append(write_result("mpc", payload, cfg.out or None)))
    print(f"wrote {paths[-1]}")
