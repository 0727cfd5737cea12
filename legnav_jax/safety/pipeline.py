"""The advisor's whole run: collect rollouts, label them, train the four heads (collision
and fall, full and lightweight), score them on held-out episodes, write weights and
metrics.

Episodes are split into training and held-out sets by episode (a seeded permutation), so
no step of a held-out episode is ever trained on. Steps with a non-finite simulator state
are flagged (counted in the report, and the labels drop them and every later step of
their episode), never trained on.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from legnav_jax.control import rma
from legnav_jax.safety import data, heads, labels, metrics, runtime
from legnav_jax.safety import train as train_lib

KINDS = ("collision", "fall")
"""The two heads."""

WEIGHTS = "advisor.msgpack"
"""The deployable weights file a run writes (all heads and the feature statistics)."""


@dataclasses.dataclass(frozen=True)
class AdvisorRunConfig:
    """One run of the advisor's training.

    Attributes:
      collect: the rollouts.
      train: each head's optimisation.
      episodes: episodes collected (training and held-out together).
      collect_batch: episodes simulated in one jitted call.
      held_out_share: share of the episodes held out for scoring.
      horizon: the fall label's window, steps.
      threshold: the probability above which a head predicts its event.
      precision_floor: precision at which the best recall is reported (the goal's 0.8).
      variants: head shapes trained for each kind (``heads.VARIANTS`` names).
      seed: the run's seed.
    """

    collect: data.CollectConfig = data.CollectConfig()
    train: train_lib.TrainConfig = train_lib.TrainConfig()
    episodes: int = 1024
    collect_batch: int = 1024
    held_out_share: float = 0.25
    horizon: int = labels.FALL_HORIZON
    threshold: float = 0.5
    precision_floor: float = 0.8
    variants: tuple[str, ...] = ("full", "light")
    seed: int = 0

    def __post_init__(self):
        if not 0 < self.held_out_share < 1:
            raise ValueError(f"held_out_share must be in (0, 1), got {self.held_out_share}")
        if self.episodes < 2:
            raise ValueError("need at least 2 episodes (one trained on, one held out)")
        unknown = set(self.variants) - set(heads.VARIANTS)
        if unknown:
            raise ValueError(f"unknown head variants {sorted(unknown)}; use {list(heads.VARIANTS)}")


@dataclasses.dataclass
class Rollouts:
    """Host copies of the collected episodes (numpy, time first).

    Attributes:
      pairs: [T, E, 42] float32.
      command: [T, E, 2] float32 (vx m/s, wz rad/s).
      labels: the labels (:class:`~legnav_jax.safety.labels.Labels`, numpy leaves).
      friction, payload, terrain: [E] each episode's list values.
      low_obstacle: [E] bool, a low box is in its way.
      invalid_episodes: episodes whose simulation produced a non-finite state.
      steps_per_second: simulated steps (all episodes) per wall-clock second, compile
        included.
    """

    pairs: np.ndarray
    command: np.ndarray
    labels: labels.Labels
    friction: np.ndarray
    payload: np.ndarray
    terrain: np.ndarray
    low_obstacle: np.ndarray
    invalid_episodes: int
    steps_per_second: float


def collect(config: AdvisorRunConfig, log: Callable[[str], None] = print) -> Rollouts:
    """Simulates and labels ``config.episodes`` episodes."""
    collector = data.make(config.collect)
    params = collector.default_params()
    rollout = jax.jit(collector.rollout, static_argnums=())
    label = jax.jit(lambda r: labels.label_batch(r.collided, r.fell, r.invalid, config.horizon))
    key = jax.random.key(config.seed)
    parts: list[dict[str, np.ndarray]] = []
    started = time.perf_counter()
    done = 0
    while done < config.episodes:
        batch = min(config.collect_batch, config.episodes - done)
        k_cond, k_run = jax.random.split(jax.random.fold_in(key, done))
        conds = collector.draw_conditions(params, k_cond, batch)
        records = rollout(params, conds, k_run)
        lab = label(records)
        parts.append(
            jax.device_get(
                {
                    "pairs": records.pair,
                    "command": records.command,
                    "labels": lab,
                    "friction": conds.factors.friction,
                    "payload": conds.factors.payload,
                    "terrain": conds.factors.terrain_scale,
                    "low_obstacle": jnp.any(conds.low, -1),
                    "invalid": jnp.any(records.invalid, 0),
                }
            )
        )
        done += batch
        log(f"collected {done}/{config.episodes} episodes ({time.perf_counter() - started:.1f} s)")
    seconds = time.perf_counter() - started
    cat = lambda name, axis: np.concatenate([p[name] for p in parts], axis)  # noqa: E731
    lab = jax.tree_util.tree_map(
        lambda *xs: np.concatenate(xs, axis=xs[0].ndim - 1), *[p["labels"] for p in parts]
    )
    invalid = int(cat("invalid", 0).sum())
    if invalid:
        log(f"warning: {invalid} episodes produced a non-finite state (their later steps dropped)")
    return Rollouts(
        pairs=cat("pairs", 1),
        command=cat("command", 1),
        labels=lab,
        friction=cat("friction", 0),
        payload=cat("payload", 0),
        terrain=cat("terrain", 0),
        low_obstacle=cat("low_obstacle", 0),
        invalid_episodes=invalid,
        steps_per_second=config.episodes * config.collect.steps / seconds,
    )


def split_episodes(episodes: int, share: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(train, held-out) episode indices: a seeded permutation, ``share`` held out (at
    least one each)."""
    order = np.random.default_rng(seed).permutation(episodes)
    held = min(max(1, round(share * episodes)), episodes - 1)
    return np.sort(order[held:]), np.sort(order[:held])


def _select(rollouts: Rollouts, episodes: np.ndarray) -> Rollouts:
    lab = rollouts.labels
    per_step = lambda x: x[:, episodes]  # noqa: E731
    return dataclasses.replace(
        rollouts,
        pairs=per_step(rollouts.pairs),
        command=per_step(rollouts.command),
        labels=lab.replace(
            collision=per_step(lab.collision),
            fall=per_step(lab.fall),
            collision_known=per_step(lab.collision_known),
            fall_known=per_step(lab.fall_known),
            fall_step=lab.fall_step[episodes],
            end_step=lab.end_step[episodes],
        ),
        friction=rollouts.friction[episodes],
        payload=rollouts.payload[episodes],
        terrain=rollouts.terrain[episodes],
        low_obstacle=rollouts.low_obstacle[episodes],
    )


def _targets(rollouts: Rollouts, kind: str) -> tuple[np.ndarray, np.ndarray]:
    lab = rollouts.labels
    if kind == "collision":
        return np.asarray(lab.collision), np.asarray(lab.collision_known)
    return np.asarray(lab.fall), np.asarray(lab.fall_known)


def score(config: AdvisorRunConfig, kind: str, prob: np.ndarray, held: Rollouts) -> dict[str, Any]:
    """Scores of one head's probabilities [T, E] on the held-out episodes."""
    label, known = _targets(held, kind)
    s, y = prob[known], label[known]
    steps = prob.shape[0]
    per_episode = lambda x: np.broadcast_to(x[None, :], (steps, x.shape[0]))[known]  # noqa: E731
    groups = {
        "friction": per_episode(held.friction),
        "payload": per_episode(held.payload),
        "terrain": per_episode(held.terrain),
        "speed": np.round(held.command[..., 0][known], 3),
    }
    if kind == "collision":
        groups["low_obstacle"] = per_episode(held.low_obstacle)
    out = {
        **metrics.binary_scores(s, y, config.threshold),
        "best_recall_at_precision": metrics.recall_at_precision(s, y, config.precision_floor),
        "by_condition": metrics.by_condition(s, y, groups, config.threshold),
    }
    if kind == "fall":
        masked = np.where(known, prob, np.nan)
        out["lead"] = metrics.fall_lead_times(
            masked, np.asarray(held.labels.fall_step), config.horizon, config.threshold
        )
    return out


def run(
    config: AdvisorRunConfig, run_dir: Path, log: Callable[[str], None] = print
) -> dict[str, Any]:
    """Collects, trains every head and scores it; writes ``run_dir/advisor.msgpack``,
    checkpoints under ``run_dir/<kind>_<variant>/`` and returns the report."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    rollouts = collect(config, log)
    collect_seconds = time.perf_counter() - started
    train_ids, held_ids = split_episodes(config.episodes, config.held_out_share, config.seed)
    trained, held = _select(rollouts, train_ids), _select(rollouts, held_ids)
    stats = train_lib.feature_stats(trained.pairs, np.asarray(trained.labels.collision_known))
    padded_train = train_lib.pad_episodes(trained.pairs)
    padded_held = jnp.asarray(train_lib.pad_episodes(held.pairs))
    steps, held_n = held.pairs.shape[0], held.pairs.shape[1]
    t_idx, e_idx = np.meshgrid(np.arange(steps), np.arange(held_n), indexing="ij")
    all_held = jnp.asarray(np.stack([e_idx.ravel(), t_idx.ravel()], -1).astype(np.int32))

    report: dict[str, Any] = {
        "robot": config.collect.robot,
        "controller": config.collect.controller,
        "rma_weights": config.collect.rma_weights,
        "episodes": {"train": int(train_ids.size), "held_out": int(held_ids.size)},
        "steps_per_episode": config.collect.steps,
        "invalid_episodes": rollouts.invalid_episodes,
        "collect_seconds": collect_seconds,
        "collect_steps_per_second": rollouts.steps_per_second,
        "label_rates": {},
        "heads": {},
    }
    weights: dict[str, Any] = {
        "robot": config.collect.robot,
        "controller": config.collect.controller,
        "sample_dt": data.SAMPLE_DT,
        "horizon": config.horizon,
        "stats": {"mean": np.asarray(stats.mean), "std": np.asarray(stats.std)},
        "heads": {},
    }
    key = jax.random.key(config.seed + 1)
    for kind in KINDS:
        label, known = _targets(trained, kind)
        samples = train_lib.make_samples(padded_train, label, known)
        held_label, held_known = _targets(held, kind)
        report["label_rates"][kind] = {
            "train_positive_share": float(label[known].mean()) if known.any() else float("nan"),
            "held_out_positive_share": (
                float(held_label[held_known].mean()) if held_known.any() else float("nan")
            ),
        }
        for variant in config.variants:
            name = f"{kind}_{variant}"
            head = heads.VARIANTS[variant]
            log(f"training {name} ({samples.size} samples)")
            meta = {"robot": config.collect.robot, "head": name, "config": _plain(config)}
            state, info = train_lib.train_head(
                head,
                config.train,
                stats,
                samples,
                jax.random.fold_in(key, len(report["heads"])),
                run_dir / name,
                meta,
                log,
            )
            predict = train_lib.make_predict(head, config.train)
            prob = np.asarray(predict(state.params, stats, padded_held, all_held))
            prob = prob.reshape(steps, held_n)
            if not np.all(np.isfinite(prob)):
                raise FloatingPointError(f"{name} produced non-finite probabilities")
            report["heads"][name] = {**info, **score(config, kind, prob, held)}
            weights["heads"][name] = runtime.head_entry(state.params, head)
    rma.export(run_dir / WEIGHTS, weights)
    report["total_seconds"] = time.perf_counter() - started
    return report


def _plain(config: Any) -> Any:
    return json.loads(json.dumps(dataclasses.asdict(config), default=str))


def table(report: dict[str, Any]) -> str:
    """A short text table of the heads' held-out scores."""
    rows = [
        f"{'head':<16}{'prec':>7}{'recall':>8}{'F1':>7}{'AUC':>7}{'R@P.8':>7}{'lead s':>8}"
        f"{'pos':>8}{'n':>9}"
    ]
    for name, h in report["heads"].items():
        lead = h.get("lead", {}).get("lead_median_s", float("nan"))
        rows.append(
            f"{name:<16}{h['precision']:>7.3f}{h['recall']:>8.3f}{h['f1']:>7.3f}"
            f"{h['roc_auc']:>7.3f}{h['best_recall_at_precision']['recall']:>7.3f}"
            f"{lead:>8.2f}{h['positives']:>8d}{h['samples']:>9d}"
        )
    return "\n".join(rows)
