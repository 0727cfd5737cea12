"""``python -m legnav_jax.safety train``: the safety advisor's run in one command.

Collects rollouts of the walking policy among obstacles in MJX, labels them, trains the
collision and fall heads (full and lightweight) and scores them on held-out episodes;
writes ``RUN_DIR/advisor.msgpack`` (the runtime's weights), head checkpoints and
``RUN_DIR/metrics.json`` (or ``--out``), and prints a short table last. The options
override the configs' defaults (the seed's).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

from legnav_jax.safety import data, pipeline
from legnav_jax.safety import train as train_lib


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m legnav_jax.safety", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("train", help="collect, label, train and score the advisor's heads")
    t.add_argument("--robot", default=data.CollectConfig.robot)
    t.add_argument(
        "--controller",
        default=data.CollectConfig.controller,
        help="walking policy: a registered controller (rma, raibert, mpc)",
    )
    t.add_argument(
        "--rma-weights",
        default="",
        help=f"RMA weights file (default: the controller's search; {data.DEFAULT_RMA_WEIGHTS} "
        "holds trained A1 weights)",
    )
    t.add_argument("--episodes", type=int, default=pipeline.AdvisorRunConfig.episodes)
    t.add_argument("--collect-batch", type=int, default=pipeline.AdvisorRunConfig.collect_batch)
    t.add_argument("--steps", type=int, default=data.CollectConfig.steps, help="0.01 s steps")
    t.add_argument("--iterations", type=int, default=train_lib.TrainConfig.iterations)
    t.add_argument("--batch-size", type=int, default=train_lib.TrainConfig.batch_size)
    t.add_argument("--chunk", type=int, default=train_lib.TrainConfig.chunk)
    t.add_argument("--learning-rate", type=float, default=train_lib.TrainConfig.learning_rate)
    t.add_argument("--held-out-share", type=float, default=pipeline.AdvisorRunConfig.held_out_share)
    t.add_argument("--variants", default="full,light", help="comma-separated head variants")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--run-dir", default="", help="default runs/advisor_<robot>")
    t.add_argument("--out", default="", help="metrics JSON (default RUN_DIR/metrics.json)")
    return p


def config_from(args: argparse.Namespace) -> pipeline.AdvisorRunConfig:
    """The run config of parsed ``train`` arguments."""
    base = pipeline.AdvisorRunConfig()
    collect = dataclasses.replace(
        base.collect,
        robot=args.robot,
        controller=args.controller,
        rma_weights=args.rma_weights,
        steps=args.steps,
    )
    train = dataclasses.replace(
        base.train,
        iterations=args.iterations,
        batch_size=args.batch_size,
        chunk=min(args.chunk, args.iterations),
        learning_rate=args.learning_rate,
    )
    return dataclasses.replace(
        base,
        collect=collect,
        train=train,
        episodes=args.episodes,
        collect_batch=min(args.collect_batch, args.episodes),
        held_out_share=args.held_out_share,
        variants=tuple(v for v in args.variants.split(",") if v),
        seed=args.seed,
    )


def _finite(x):
    """JSON-safe: NaN and inf as null."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def main(argv: Sequence[str] | None = None) -> None:
    args = _parser().parse_args(argv)
    config = config_from(args)
    run_dir = Path(args.run_dir or f"runs/advisor_{config.collect.robot}")
    report = pipeline.run(config, run_dir)
    report["config"] = pipeline._plain(config)
    out = Path(args.out) if args.out else run_dir / "metrics.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(_finite(report), indent=1, default=float))
    print(f"metrics: {out}; weights: {run_dir / pipeline.WEIGHTS}")
    print(
        f"collect {report['collect_seconds']:.1f} s "
        f"({report['collect_steps_per_second']:.0f} steps/s), "
        f"total {report['total_seconds']:.1f} s, invalid episodes {report['invalid_episodes']}"
    )
    print(pipeline.table(report))


if __name__ == "__main__":
    main()
