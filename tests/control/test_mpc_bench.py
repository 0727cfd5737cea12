"""``python -m legnav_jax.bench mpc`` at a tiny batch: every entry, and what it reports."""

import json

import pytest

from legnav_jax.bench import mpc as bench_mpc
from legnav_jax.control import mpc


@pytest.fixture(scope="module")
def payload():
    cfg = bench_mpc.BenchConfig(robot="a1", batch_sizes="2", repeats=1, warmup_ticks=3)
    written = []
    payload = bench_mpc.run(cfg, on_row=lambda p: written.append(json.dumps(p)))
    # The payload so far is handed out after every batch size (main writes it then).
    assert len(written) == 1 and json.loads(written[0])["results"][0]["controller"]["batch"] == 2
    return payload


@pytest.mark.slow
def test_entries_report_rates_and_quality(payload):
    assert payload["problem"] == {"variables": 120, "constraints": 200}
    (row,) = payload["results"]
    assert set(row) == {"qp_cholesky", "qp_explicit_inverse", "build_and_solve", "controller"}
    for entry in row.values():
        assert entry["batch"] == 2 and entry["per_s"] > 0 and entry["compile_s"] > 0
    # Cold starts at the default budget meet the accuracy bar on the CPU.
    assert row["qp_cholesky"]["converged"] == 1.0
    assert row["qp_cholesky"]["max_violation"] < 1e-4


@pytest.mark.slow
def test_controller_tick_is_warm_started_at_the_controller_budget(payload):
    ctrl = payload["results"][0]["controller"]
    assert ctrl["iterations"] == mpc.WARM_SOLVER.iterations
    assert ctrl["finite_torques"]
    # After the closed-loop warm-up every robot's tick converges at the warm budget.
    assert ctrl["converged"] == 1.0


def test_bad_settings_raise():
    with pytest.raises(ValueError, match="warmup-ticks"):
        bench_mpc.BenchConfig(warmup_ticks=0)
    with pytest.raises(ValueError, match="divisible"):
        bench_mpc.BenchConfig(controller_iterations=61, controller_rho_updates=2)
    with pytest.raises(ValueError, match="batch-sizes"):
        bench_mpc.BenchConfig(batch_sizes="4096,x")
