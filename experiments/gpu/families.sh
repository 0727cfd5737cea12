#!/usr/bin/env bash
# One GPU call (device tool, carry .whl and, from the second call on, .study): cells of the
# leave-one-family-out study (python -m legnav_jax.study families) until DEADLINE minutes,
# then the study folder without its checkpoints back under $OUT, so the next call goes on.
#
#   ROBOT (spot), FAMILIES (every family), HELD_OUT (each), SEEDS (2), BUDGET (30M),
#   PRESET (auto: the GPU preset), EVAL_SCENES (40 val scenes = 400 episodes per family),
#   BASELINES (all,rooms), TRAIN_ARGS (a knob, e.g. '--depth 64x48'),
#   DEADLINE (8.5 minutes), MIN_TRAIN (1.5: a training run starts only with this many
#   minutes left, since a run cut short does not travel back).
#   STATE: a study.tgz of an earlier call (e.g. .study/families_spot.tgz), or a study
#   folder (experiments/results/families_spot_h100), to go on from.
#   OUT gets study.tgz (cells, summary, figure, metrics logs), table.txt, summary.json
#   and study.log.
set -uo pipefail
OUT=${OUT:-out}; ROBOT=${ROBOT:-spot}; FAMILIES=${FAMILIES:-}; HELD_OUT=${HELD_OUT:-}
SEEDS=${SEEDS:-2}; BUDGET=${BUDGET:-30M}; PRESET=${PRESET:-auto}
EVAL_SCENES=${EVAL_SCENES:-40}; BASELINES=${BASELINES-all,rooms}; TRAIN_ARGS=${TRAIN_ARGS:-}
DEADLINE=${DEADLINE:-8.5}; MIN_TRAIN=${MIN_TRAIN:-1.5}; STATE=${STATE:-}
mkdir -p "$OUT"
source "$(dirname "$0")/wheels.sh"
# Evaluations of one scene set share their compiled programs (params are inputs) through
# the JAX cache that wheels.sh sets.
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
STUDY=/tmp/families_$ROBOT
rm -rf "$STUDY"; mkdir -p "$STUDY"
if [ -d "$STATE" ]; then cp -r "$STATE"/. "$STUDY"/
elif [ -n "$STATE" ]; then tar -xzf "$STATE" -C "$STUDY"; fi
flags=(--out "$STUDY" --robot "$ROBOT" --train-seeds "$SEEDS" --budget "$BUDGET"
  --preset "$PRESET" --eval-scenes "$EVAL_SCENES" --baselines "$BASELINES"
  --deadline-minutes "$DEADLINE" --min-train-minutes "$MIN_TRAIN")
[ -n "$FAMILIES" ] && flags+=(--families "$FAMILIES")
[ -n "$HELD_OUT" ] && flags+=(--held-out "$HELD_OUT")
[ -n "$TRAIN_ARGS" ] && flags+=(--train-args "$TRAIN_ARGS")
start=$(date +%s)
limit=$(python3 -c "print(int(60 * $DEADLINE + 90))")
timeout "$limit" python3 -m legnav_jax.study families "${flags[@]}" > "$OUT/study.log" 2>&1
echo "study rc=$? wall=$(( $(date +%s) - start )) s"
python3 -m legnav_jax.study families "${flags[@]}" --summary-only > /dev/null 2>&1
tar -C "$STUDY" --exclude='*/checkpoints' --exclude='*/tb' -czf "$OUT/study.tgz" .
cp "$STUDY/table.txt" "$STUDY/summary.json" "$OUT/" 2>/dev/null
grep -E "Error|error:" "$OUT/study.log" | tail -5
grep -E ": training|steps in|deadline|success" "$OUT/study.log" | tail -30
cat "$STUDY/table.txt" 2>/dev/null
