#!/usr/bin/env bash
# Issue "measured data from a robot we did not build", part 4, in resumable one-GPU cells:
# the lab's robots (MuJoCo Menagerie's A1 and Spot, ../shared/external_robots) logged with
# Raibert and MPC, analysed blind against the kinematic model, kinematic policies trained
# with the base (no noise) and with the fitted model, and evaluated in MJX on the lab's
# robot and on the project's own model.
#
#   OUT=$OUT CELLS="logs" bash experiments/gpu/external_transfer.sh
#   OUT=$OUT CELLS="train:a1:base:0" bash experiments/gpu/external_transfer.sh
#   OUT=$OUT CELLS="external:a1:0" bash experiments/gpu/external_transfer.sh
#
# Cells (each fits in one ten-minute device call; commit $OUT/external_transfer/ into
# experiments/results/external_transfer/ after each, and later cells read the models from
# there):
#   logs                     collect ROBOTS x CONTROLLERS on the external models (EPISODES
#                            x 30 s of piecewise-random commands) and analyse each log
#                            against the kinematic model with no noise (--base none)
#   train:ROBOT:NOISE:SEED   train kinematic PointNav for MINUTES with NOISE base (none)
#                            or fitted (the logs cell's <robot>_raibert/model.json),
#                            evaluate it kinematic on the val split and export its policy
#                            (a few MB, python -m legnav_jax.agents.checkpoint export) into
#                            policy/; a seed's base and fitted cells fit one call (a
#                            cell whose policy is committed without its kinematic eval
#                            only evaluates that policy)
#   external:ROBOT:SEEDS     evaluate the committed base and fitted policies of SEEDS (one
#                            seed, or several joined by commas: 0,1,2) in MJX (Raibert) on
#                            the project's model, then on the lab's, all of them in one
#                            batch (eval --together), so the seeds share one pass of
#                            the slowest episode's steps; the lab's A1 runs
#                            0.002 s steps with 100 solver iterations, 28x the time of the
#                            project's A1 per navigation step on a 2-core CPU (bench
#                            dynamic, batch 2; experiments/results/bench_dynamic_a1_*_cpu),
#                            so the cell pauses
#                            after EVAL_MINUTES (eval --max-minutes) and its next call
#                            resumes from the committed progress file
# A cell whose result JSON already exists under RESULTS is skipped.
set -uo pipefail
OUT=${OUT:?set OUT}; CELLS=${CELLS:-logs}
ROBOTS=${ROBOTS:-a1 spot}; CONTROLLERS=${CONTROLLERS:-raibert mpc}
EPISODES=${EPISODES:-256}; MINUTES=${MINUTES:-2.5}; EVAL_EPISODES=${EVAL_EPISODES:-220}
EVAL_MINUTES=${EVAL_MINUTES:-7}  # external cell: its evaluations pause within this (compiles included)
# ... checked after every CHUNK_STEPS navigation steps: eval --max-minutes counts from the
# eval's start and pauses before a piece that would end past it (one as long as the last:
# 100 s for 5 steps of the lab's A1 at 1,320 robots on an H200), since a call's time limit
# that ends the eval before it pauses loses everything since the last pause (2026-12-24:
# steps 20-35, 558 s of an H200, when the eval still paused only after the piece that
# passed its time, and counted from after its start-up).
CHUNK_STEPS=${CHUNK_STEPS:-5}
# Between pieces the unfinished episodes move into a batch half as large whenever they fit,
# down to COMPACT environments (eval --compact; 0: off): 220 robots step 2.6x faster than
# 1,320 (mjx_speed_a1_external_h100), and most episodes end long before the slowest.
COMPACT=${COMPACT:-64}
RESULTS=${RESULTS:-experiments/results/external_transfer}
EXTERNAL=${EXTERNAL:-../shared/external_robots}
py=${PYTHON:-python3}
# The device image has no MuJoCo (carry: [".whl"]); compiled programs persist (JAX_CACHE).
source "$(dirname "$0")/wheels.sh"
dest=$OUT/external_transfer; mkdir -p "$dest"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
model_of() { case $1 in a1) echo "$EXTERNAL/unitree_a1/scene.xml" ;; spot) echo "$EXTERNAL/boston_dynamics_spot/scene.xml" ;; esac; }
summary=()

# eval_pair WHAT [EVAL FLAGS]: the seed's committed base and fitted policies in MJX (Raibert)
# on the val split, in one batch (eval --together), reports eval_WHAT.json. It pauses
# (status 3) once the cell has run EVAL_MINUTES, compilation included, with its progress
# beside the first report; the next call of the cell copies the committed progress back and
# goes on. --noise none: the kinematic noise a policy was trained with does not act in MJX,
# and runs evaluated together must agree on it.
eval_pair() {
  local what=$1 n name rc left log progress committed
  shift
  local runs=() outs=()
  for s in ${seeds//,/ }; do
    for n in base fitted; do
      name=${robot}_${n}_s${s}
      if [ -f "$RESULTS/$name/eval_$what.json" ]; then summary+=("$name $what: done before"); continue; fi
      if [ ! -d "$RESULTS/$name/policy/checkpoints" ]; then
        summary+=("$name $what: no $RESULTS/$name/policy (run train:$robot:$n:$s first)"); return 1
      fi
      mkdir -p "$dest/$name"; runs+=("$RESULTS/$name/policy"); outs+=("$dest/$name/eval_$what.json")
    done
  done
  [ ${#runs[@]} -gt 0 ] || return 0
  local together=()
  [ ${#runs[@]} -gt 1 ] && together=(--together "${runs[@]:1}" --together-out "${outs[@]:1}")
  log=$dest/${robot}_s${seeds//,/_}_$what.log
  progress=${outs[0]}.progress.npz
  committed=$RESULTS/$(basename "$(dirname "${outs[0]}")")/$(basename "$progress")
  [ -f "$committed" ] && cp "$committed" "$progress"
  left=$(awk -v m="$EVAL_MINUTES" -v s="$(( $(date +%s) - cell_start ))" 'BEGIN { print m - s / 60 }')
  if awk -v l="$left" 'BEGIN { exit !(l < 0.5) }'; then
    summary+=("${robot}_s${seeds} $what: not started, EVAL_MINUTES spent"); return 3
  fi
  local start=$(date +%s)
  $py -m legnav_jax.eval --checkpoint "${runs[0]}" "${together[@]}" --sim dynamic \
    --controller raibert --noise none --split val --num-episodes "$EVAL_EPISODES" --seeds 1 \
    --out "${outs[0]}" --max-minutes "$left" --chunk-steps "$CHUNK_STEPS" --compact "$COMPACT" "$@" >> "$log" 2>&1
  rc=$?
  echo "${what}_s=$(( $(date +%s) - start )) policies=${#runs[@]} rc=$rc" >> "$log"
  local state=finished
  [ $rc -eq 3 ] && state="paused (progress in $progress, $(awk -v b="$(stat -c %s "$progress")" 'BEGIN { printf "%.1f", b / 1e6 }') MB: commit it, run the cell again)"
  [ $rc -ne 0 ] && [ $rc -ne 3 ] && state="failed (rc=$rc)"
  summary+=("${robot}_s${seeds} $what: $state, $(( $(date +%s) - start )) s for ${#runs[@]} policies; $(grep -h '^success\|^spl\|^paused' "$log" | tr -s ' ' | tr '\n' ' ')")
  return $rc
}

# eval_kinematic CHECKPOINT NAME: the train cell's kinematic val evaluation, into NAME/.
eval_kinematic() {
  $py -m legnav_jax.eval --checkpoint "$1" --sim kinematic --noise none --split val \
    --num-episodes "$EVAL_EPISODES" --seeds 1 --out "$dest/$2/eval_kinematic.json" \
    > "$dest/$2/eval.log" 2>&1
}

for cell in $CELLS; do
  IFS=: read -r kind robot noise seed <<< "$cell"
  if [ "$kind" = logs ]; then
    for r in $ROBOTS; do
      for c in $CONTROLLERS; do
        name=${r}_${c}
        if [ -f "$RESULTS/$name/report.json" ]; then summary+=("$name: done before"); continue; fi
        start=$(date +%s)
        $py -m legnav_jax.discrepancy collect --robot "$r" --controller "$c" \
          --measured-model "$(model_of "$r")" --no-self-collisions --episodes "$EPISODES" \
          --steps 30 --batch "$EPISODES" --out "$dest/$name.csv" > "$dest/$name.collect.log" 2>&1
        $py -m legnav_jax.discrepancy analyze "$dest/$name.csv" --base none --out "$dest/$name" \
          > "$dest/$name.analyze.log" 2>&1
        summary+=("$name: rc=$? $(( $(date +%s) - start )) s; $(grep -h 'effects\|held-out' "$dest/$name.analyze.log" | tr '\n' ' ')")
      done
    done
  elif [ "$kind" = train ]; then
    name=${robot}_${noise}_s${seed}
    if [ -f "$RESULTS/$name/eval_kinematic.json" ] && [ -d "$RESULTS/$name/policy/checkpoints" ]; then
      summary+=("$name: done before"); continue
    fi
    case $noise in
      base) noise_arg=none ;;
      fitted) noise_arg=$RESULTS/${robot}_raibert/model.json
        [ -f "$noise_arg" ] || { summary+=("$name: no $noise_arg (run the logs cell first)"); continue; } ;;
      *) summary+=("$name: noise must be base or fitted"); continue ;;
    esac
    run=${RUNS:-$OUT/runs}/$name; mkdir -p "$dest/$name"
    if [ -d "$RESULTS/$name/policy/checkpoints" ]; then
      # trained and exported by a call whose time ran out before the evaluation
      cp -rn "$RESULTS/$name/." "$dest/$name/"
      eval_kinematic "$RESULTS/$name/policy" "$name"
      summary+=("$name: evaluated its committed policy; $(grep -h '^success\|^spl' "$dest/$name/eval.log" | tr -s ' ' | tr '\n' ' ')")
      continue
    fi
    nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$dest/$name/card.txt" 2>&1
    start=$(date +%s)
    $py -m legnav_jax.train --robot "$robot" --noise "$noise_arg" --seed "$seed" \
      --max-minutes "$MINUTES" --run-dir "$run" > "$dest/$name/train.log" 2>&1
    trained=$(( $(date +%s) - start ))
    cp "$run/metrics.jsonl" "$dest/$name/" 2>/dev/null
    $py -m legnav_jax.agents.checkpoint export "$run" "$dest/$name/policy" >> "$dest/$name/train.log" 2>&1
    eval_kinematic "$run" "$name"
    echo "trained_s=$trained total_s=$(( $(date +%s) - start ))" > "$dest/$name/time.txt"
    summary+=("$name: trained $trained s; $(grep -h '^success\|^spl' "$dest/$name/eval.log" | tr -s ' ' | tr '\n' ' ')")
  elif [ "$kind" = external ]; then
    seeds=$noise  # external:ROBOT:SEED or external:ROBOT:S1,S2,...
    cell_start=$(date +%s)
    nvidia-smi --query-gpu=name,memory.total --format=csv,noheader >> "$dest/${robot}_s${seeds//,/_}_mjx_card.txt" 2>&1
    eval_pair ours && eval_pair external --measured-model "$(model_of "$robot")" --no-self-collisions
  else
    summary+=("$cell: unknown cell (logs, train:ROBOT:base|fitted:SEED, external:ROBOT:SEED[,SEED...])")
  fi
done
printf '%s\n' "${summary[@]}" | tee "$dest/summary.txt"
