#!/usr/bin/env bash
# One GPU call (device tool, carry .whl and .ext): where the time of a measured model's
# MJX steps goes (issue 62: the lab's A1, 1,320 environments, runs 31 s a navigation step
# on an H200, 62 ms a physics step of the batch, so one evaluation takes hours).
#   CASES, in order of what matters most (the deadline cuts the last), each
#   "LINESEARCH:BATCH:FLAGS" (FLAGS: none, or graphs for
#   XLA_FLAGS=--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL, which runs loops as
#   CUDA graphs without reading each trip's condition back to the host), each timed by
#   `bench dynamic` (one move of NAV_DT s, the median of REPEATS runs) into
#   $OUT/speed_<k>.json; a case ending in ":profile" moves PROFILE_NAV_DT s instead,
#   timed once, and one more run of it is traced for its kernels a physics step and the
#   share of the wall time the device was busy (every kernel is a trace event: keep it
#   short). A profile under graphs would count graph launches, not kernels.
# WALK_FIRST (5): untimed runs of one move the robots walk before any timing (bench
# dynamic --walk-first), so the cases time walking robots among walls, as an evaluation's
# steps are (0: from standing, as the H100 cases of 2026-12-24 did; a walking batch pays
# more solver iterations).
# MODEL (the lab's A1) and ROBOT (a1) pick the robot; BENCH_FLAGS are appended to every
# bench command (later flags win). DEADLINE_S (540): no case runs past it (each case's
# timeout is cut to the time left and a case with under 20 s left is skipped), so the
# table is always printed last. PYTHON (python3) runs everything; NO_WHEELS=1 skips
# experiments/gpu/wheels.sh (the carried wheels, .whl/*.whl, where mujoco is missing).
# OUT gets at most 8 files: speed_<k>.json (at most 6 cases), logs.tar.gz, summary.txt.
set -uo pipefail
OUT=${OUT:-out}; py=${PYTHON:-python3}
deadline=${DEADLINE_S:-540}
MODEL=${MODEL:-.ext/external_robots/unitree_a1/scene.xml}; ROBOT=${ROBOT:-a1}
CASES=${CASES:-early_exit:1320:none early_exit:1320:graphs early_exit:1320:none:profile scan:1320:graphs early_exit:220:none scan:1320:none}
NAV_DT=${NAV_DT:-0.2}; REPEATS=${REPEATS:-2}; PROFILE_NAV_DT=${PROFILE_NAV_DT:-0.02}
WALK_FIRST=${WALK_FIRST:-5}
BENCH_FLAGS=${BENCH_FLAGS:-}
GRAPHS="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL"
start=$(date +%s)
work=$(mktemp -d /tmp/mjx_speed.XXXXXX); logs=$work/logs
mkdir -p "$OUT" "$logs"
read -r -a cases <<< "$CASES"
if (( ${#cases[@]} > 6 )); then echo "CASES: at most 6 (8 files come back)" >&2; exit 2; fi
# The wheels only where mujoco is missing (a held machine has them in /tmp/site).
[ -z "${NO_WHEELS:-}" ] && source "$(dirname "$0")/wheels.sh"
export PYTHONUNBUFFERED=1
# The reset program and every case's compilations are shared through the cache.
export JAX_COMPILATION_CACHE_DIR=$work/jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
STEP_TAIL=20; STEP_HIDE='^\{|warp'
source "$(dirname "$0")/steps.sh"

k=0
for case in "${cases[@]}"; do
  k=$(( k + 1 ))
  IFS=: read -r linesearch batch flags profile <<< "$case"
  case $flags in
    none) xla="" ;;
    graphs) xla=$GRAPHS ;;
    *) echo "case $case: FLAGS must be none or graphs" >&2; exit 2 ;;
  esac
  extra=(--nav-dt "$NAV_DT" --repeats "$REPEATS" --walk-first "$WALK_FIRST")
  [ "$profile" = profile ] && extra=(--nav-dt "$PROFILE_NAV_DT" --repeats 1
    --walk-first "$WALK_FIRST" --profile "$work/traces/$k")
  echo "=== case $k: $linesearch, $batch robots, XLA_FLAGS='$xla' ${profile:+(profiled)} ==="
  step "case_$k" 400 env XLA_FLAGS="$xla" $py -m legnav_jax.bench dynamic --robots "$ROBOT" \
    --batch-sizes "$batch" --nav-steps 1 --measured-model "$MODEL" --no-self-collisions \
    --linesearch "$linesearch" "${extra[@]}" --out "$OUT/speed_$k.json" $BENCH_FLAGS
done

tar -czf "$OUT/logs.tar.gz" -C "$work" logs
{
  echo "=== steps ==="
  printf '%s\n' "${steps_log[@]}"
  $py experiments/gpu/mjx_speed_summary.py "$OUT" --cases ${#cases[@]}
  echo "total $(( $(date +%s) - start )) s"
} | tee "$OUT/summary.txt"
rm -rf "$work"
