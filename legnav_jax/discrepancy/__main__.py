"""Command line of the discrepancy analysis.

python -m legnav_jax.discrepancy analyze LOG.csv --out DIR
    [--base none|coupled|decoupled|model.json]
python -m legnav_jax.discrepancy analyze --poses POSES.csv --commands COMMANDS.csv --out DIR
python -m legnav_jax.discrepancy synth --effect NAME[:AXIS[:key=value,...]] ... --out LOG.csv
    [--seed S --episodes N --steps T --base coupled]
python -m legnav_jax.discrepancy collect --robot spot --controller raibert --out LOG.csv
    [--episodes N --steps T --hold H --seed S]

The fitted model's speed under jit + vmap + scan: ``python -m legnav_jax.bench discrepancy``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from legnav_jax.discrepancy import poses
from legnav_jax.discrepancy.analyze import analyze, base_model, write_report
from legnav_jax.discrepancy.diagnose import DiagnosisConfig
from legnav_jax.discrepancy.synth import EffectSpec, synth
from legnav_jax.velocity_log import read_log, write_log


def _analyze(args: argparse.Namespace) -> None:
    derivation = None
    if args.poses or args.commands:
        if not (args.poses and args.commands) or args.log:
            raise ValueError("a pose log needs --poses and --commands, and no velocity LOG")
        commands, dt = poses.read_commands(args.commands)
        derivation = poses.derive(poses.read_poses(args.poses), commands, dt, args.half_window)
        log, source = derivation.log, f"{args.poses} + {args.commands}"
        m = derivation.noise
        print(
            f"derived {log.steps} steps in {derivation.segments} segments "
            f"({derivation.steps_dropped} dropped at pose dropouts); pose noise "
            f"{m.sigma.round(4).tolist()} (m, m, rad) -> velocity noise "
            f"{m.velocity_std.round(4).tolist()} per step"
        )
    elif args.log:
        log, source = read_log(args.log), str(args.log)
    else:
        raise ValueError("give a velocity LOG, or a pose log with --poses and --commands")
    base = base_model(args.base, log.dt)
    result = analyze(log, base, DiagnosisConfig(alpha=args.alpha), seed=args.seed)
    path = write_report(result, log, args.out, source, args.base, derivation)
    found = ", ".join(f"{e.name}({e.axis})" for e in result.diagnosis.effects) or "none"
    h = result.heldout
    print(f"effects: {found}")
    print(
        f"held-out NLL/step {h['base_nll']:.4f} -> {h['extended_nll']:.4f}, "
        f"RMSE {h['base_rmse']:.4f} -> {h['extended_rmse']:.4f}"
    )
    print(f"wrote {path}")


def _synth(args: argparse.Namespace) -> None:
    effects = [EffectSpec.parse(e) for e in args.effect]
    base = base_model(args.base, args.dt)
    cmd, vel, _ = synth(base, effects, args.episodes, args.steps, args.seed)
    if args.pose_rate is None:
        print(f"wrote {write_log(args.out, cmd, vel, args.dt)}")
        return
    sigma = tuple(float(s) for s in args.pose_sigma.split(","))
    if len(sigma) != 3:
        raise ValueError(f"--pose-sigma needs 3 values (x m, y m, yaw rad), got {args.pose_sigma}")
    rng = np.random.default_rng(args.seed + 1)
    tracks, commands = poses.synth_pose_log(
        cmd, vel, args.dt, args.pose_rate, sigma, rng, dropout_s=args.dropout
    )
    out = Path(args.out)
    pose_path = poses.write_pose_log(out.with_name(out.stem + "_poses.csv"), tracks)
    command_path = poses.write_command_log(out.with_name(out.stem + "_commands.csv"), commands)
    print(f"wrote {pose_path} and {command_path}")


def _collect(args: argparse.Namespace) -> None:
    from legnav_jax.discrepancy.collect import CollectConfig, collect_to_csv

    cfg = CollectConfig(
        robot=args.robot,
        controller=args.controller,
        episodes=args.episodes,
        steps=args.steps,
        hold=args.hold,
        p_zero=args.p_zero,
        batch=min(args.batch, args.episodes),
        seed=args.seed,
        measured_model=args.measured_model or "",
        model_mapping=args.model_mapping or "",
        self_collisions=not args.no_self_collisions,
    )
    path, summary = collect_to_csv(cfg, args.out)
    print(
        f"{cfg.robot}/{cfg.controller}: {summary['episodes']} episodes, "
        f"{summary['steps']} steps ({summary['episodes_ended_early']} ended early by a fall, "
        f"{summary['dropped_episodes']} too short to keep) in {summary['wall_s']:.1f} s"
    )
    print(f"wrote {path}")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m legnav_jax.discrepancy",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True)
    a = sub.add_parser("analyze", help="diagnose a measured log and fit an extended model")
    a.add_argument("log", nargs="?", help="measured log (CSV: episode, t, cmd_vx, ..., wz)")
    a.add_argument("--poses", help="instead of LOG: a pose log (CSV: episode, t, x, y, yaw)")
    a.add_argument(
        "--commands", help="with --poses: the command log (CSV: episode, t, cmd_vx, cmd_vy, cmd_wz)"
    )
    a.add_argument(
        "--half-window",
        type=float,
        help="with --poses: half-width of the pose regressions at step boundaries, s",
    )
    a.add_argument("--out", required=True, help="report folder")
    a.add_argument(
        "--base",
        default="coupled",
        help="simulator model: none, coupled, decoupled or a model .json",
    )
    a.add_argument(
        "--alpha",
        type=float,
        default=DiagnosisConfig.alpha,
        help="family-wise error rate of the tests",
    )
    a.add_argument("--seed", type=int, default=0, help="seed of the episode split")
    a.set_defaults(run=_analyze)
    s = sub.add_parser("synth", help="write a synthetic log with hidden effects")
    s.add_argument(
        "--effect",
        action="append",
        default=[],
        help="NAME[:AXIS[:key=value,...]], repeatable; none = base noise only",
    )
    s.add_argument("--out", required=True, help="output CSV")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--episodes", type=int, default=30)
    s.add_argument("--steps", type=int, default=60)
    s.add_argument("--dt", type=float, default=1.0, help="control step, s")
    s.add_argument("--base", default="coupled", help="base noise: none, coupled, decoupled")
    s.add_argument(
        "--pose-rate",
        type=float,
        help="write a pose log at about this rate (Hz) and a command log "
        "(<out>_poses.csv, <out>_commands.csv) instead of a velocity log",
    )
    s.add_argument(
        "--pose-sigma", default="0.005,0.005,0.01", help="pose noise std: x m, y m, yaw rad"
    )
    s.add_argument("--dropout", type=float, default=0.0, help="s of pose dropout per odd episode")
    s.set_defaults(run=_synth)
    c = sub.add_parser("collect", help="log the MJX dynamic backend as the measured robot")
    c.add_argument("--robot", default="spot")
    c.add_argument("--controller", default="raibert")
    c.add_argument("--out", required=True, help="output CSV")
    c.add_argument("--episodes", type=int, default=64)
    c.add_argument("--steps", type=int, default=30, help="1 s navigation steps per episode")
    c.add_argument("--hold", type=int, default=3, help="steps each random command is held")
    c.add_argument(
        "--p-zero", type=float, default=0.25, help="probability that an axis of a command is zero"
    )
    c.add_argument("--batch", type=int, default=64, help="episodes simulated at once")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument(
        "--measured-model",
        help="a user's MJCF of the robot to log instead of the project's model (mapped onto "
        "the project's layout: legnav_jax.robot_model.external)",
    )
    c.add_argument("--model-mapping", help="--measured-model: its mapping file (TOML)")
    c.add_argument(
        "--no-self-collisions",
        action="store_true",
        help="the robot's parts never collide with each other (faster in MJX)",
    )
    c.set_defaults(run=_collect)
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        args.run(args)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
