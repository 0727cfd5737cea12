#!/usr/bin/env bash
# One GPU call (device tool, carry .whl and, from the second call on, .study): cells of the
# transfer study (python -m legnav_jax.study transfer) until DEADLINE minutes, then the
# study folder without its checkpoints back under $OUT, so the next call goes on.
#
#   ROBOT (spot), TRAIN, EVAL, CONDITIONS, SEEDS (3), BUDGETS (30M), MINUTES (equal
#   wall-clock; empty: none), PRESET (auto: the GPU preset; paper: 64 x 128, lr 2.5e-4),
#   FITTED (kinematic_fitted's model.json), EPISODES (val episodes per eval, evenly
#   spaced, 300: the cells of experiments/results/transfer_spot_h100 used 300; empty: all
#   1,100. A dynamic eval runs up to 150 x 250 sequential physics steps whatever the
#   batch: 46-92 s for 300 episodes on an H100, the batch's size not measured apart),
#   EVAL_SEEDS (1), DEADLINE (8.5 minutes).
#   DYN_TRAIN_ARGS: train flags of the dynamic-trained policies only.
#   STATE: a study.tgz of an earlier call (e.g. .study/transfer_spot.tgz), or a study
#   folder (experiments/results/transfer_spot_h100), to go on from.
#   OUT gets study.tgz (cells, summary, figures, metrics logs), table.txt, summary.json
#   and study.log.
set -uo pipefail
OUT=${OUT:-out}; ROBOT=${ROBOT:-spot}
TRAIN=${TRAIN:-kinematic,kinematic_fitted}
EVAL=${EVAL:-kinematic,kinematic_as_trained,kinematic_navmesh,dynamic_raibert,dynamic_raibert_fine}
CONDITIONS=${CONDITIONS:-none,slippery,payload}
SEEDS=${SEEDS:-3}; BUDGETS=${BUDGETS-30M}; MINUTES=${MINUTES:-}; PRESET=${PRESET:-auto}
FITTED=${FITTED:-experiments/results/kin2dyn/${ROBOT}_raibert/model.json}
EPISODES=${EPISODES-300}; EVAL_SEEDS=${EVAL_SEEDS:-1}; DEADLINE=${DEADLINE:-8.5}
STATE=${STATE:-}; DYN_TRAIN_ARGS=${DYN_TRAIN_ARGS:-}
mkdir -p "$OUT"
source "$(dirname "$0")/wheels.sh"
# Cells of one evaluation simulator share their compiled programs (params are inputs) through
# the JAX cache that wheels.sh sets.
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
STUDY=/tmp/study_$ROBOT
rm -rf "$STUDY"; mkdir -p "$STUDY"
if [ -d "$STATE" ]; then cp -r "$STATE"/. "$STUDY"/
elif [ -n "$STATE" ]; then tar -xzf "$STATE" -C "$STUDY"; fi
flags=(--out "$STUDY" --robot "$ROBOT" --train "$TRAIN" --eval "$EVAL"
  --conditions "$CONDITIONS" --train-seeds "$SEEDS" --budgets "$BUDGETS" --preset "$PRESET"
  --fitted-model "$FITTED" --eval-seeds "$EVAL_SEEDS" --deadline-minutes "$DEADLINE")
[ -n "$MINUTES" ] && flags+=(--minutes "$MINUTES")
[ -n "$DYN_TRAIN_ARGS" ] && flags+=(--dynamic-train-args "$DYN_TRAIN_ARGS")
[ -n "$EPISODES" ] && flags+=(--num-episodes "$EPISODES")
start=$(date +%s)
limit=$(python3 -c "print(int(60 * $DEADLINE + 60))")
timeout "$limit" python3 -m legnav_jax.study transfer "${flags[@]}" > "$OUT/study.log" 2>&1
echo "study rc=$? wall=$(( $(date +%s) - start )) s"
# Rebuild the summary from whatever cells exist (a timeout may have cut the first one).
python3 -m legnav_jax.study transfer "${flags[@]}" --summary-only > /dev/null 2>&1
tar -C "$STUDY" --exclude='*/checkpoints' --exclude='*/tb' -czf "$OUT/study.tgz" .
cp "$STUDY/table.txt" "$STUDY/summary.json" "$OUT/" 2>/dev/null
grep -E "Error|error:" "$OUT/study.log" | tail -5
grep -E ": training|steps in|deadline" "$OUT/study.log" | tail -12
cat "$STUDY/table.txt" 2>/dev/null | tail -40
