#!/usr/bin/env bash
# The one-GPU measurements behind the README's numbers, in two stages that each fit in
# ten minutes of an H100/H200:
#
#   experiments/gpu_runs.sh train OUT   # Spot kinematic PPO (time-boxed), eval, bench ppo/kinematic
#   experiments/gpu_runs.sh sim OUT     # bench dynamic/mpc, tracking stats of both controllers
#
# OUT receives run directories, JSON results and logs; a short table is printed last.
set -uo pipefail
stage=${1:?usage: gpu_runs.sh train|sim OUT}
out=${2:?usage: gpu_runs.sh train|sim OUT}
train_minutes=${TRAIN_MINUTES:-4.5}
mkdir -p "$out"
py=${PYTHON:-python3}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true

step() {  # step NAME TIMEOUT_S CMD...: runs CMD, logs to OUT/NAME.log, never aborts the stage
  local name=$1 limit=$2
  shift 2
  local t0=$SECONDS
  timeout "$limit" "$@" > "$out/$name.log" 2>&1
  local rc=$?
  echo "$name rc=$rc $((SECONDS - t0)) s" | tee -a "$out/steps.txt"
  tail -n 3 "$out/$name.log"
}

case $stage in
train)
  step train_spot $((${train_minutes%.*} * 60 + 150)) "$py" -m legnav_jax.train --robot spot \
    --preset gpu --total-steps 3000000000 --max-minutes "$train_minutes" \
    --run-dir "$out/spot_kinematic" --checkpoint-every 100 --print-every 10
  step eval_spot 150 "$py" -m legnav_jax.eval --checkpoint "$out/spot_kinematic" --seeds 3 \
    --out "$out/eval_spot_kinematic.json"
  step bench_ppo 120 "$py" -m legnav_jax.bench ppo --num-envs 4096 --iterations 3 \
    --out "$out/bench_ppo.json"
  step bench_kinematic 120 "$py" -m legnav_jax.bench kinematic --batch-sizes 16384,131072,524288 \
    --resolutions 32x24,64x48 --out "$out/bench_kinematic.json"
  grep -v '^\[' "$out/train_spot.log" | tail -n 4
  grep '^\[' "$out/train_spot.log" | awk 'NR % 5 == 0' | tail -n 12
  tail -n 12 "$out/eval_spot.log"
  ;;
sim)
  step bench_dynamic 200 "$py" -m legnav_jax.bench dynamic --robots spot \
    --batch-sizes 4096,8192 --out "$out/bench_dynamic.json"
  step bench_mpc 150 "$py" -m legnav_jax.bench mpc --out "$out/bench_mpc.json"
  # Tracking statistics are not timed: all six run at once, sharing the GPU.
  export XLA_PYTHON_CLIENT_PREALLOCATE=false
  for robot in a1 aliengo spot; do
    for controller in raibert mpc; do
      step "tracking_${robot}_${controller}" 240 "$py" -m legnav_jax.control.tracking \
        --robot "$robot" --controller "$controller" --num-commands 1000 --batch 1000 \
        --out "$out/tracking" &
    done
  done
  wait
  tail -n 4 "$out/bench_dynamic.log" "$out/bench_mpc.log"
  ;;
*)
  echo "unknown stage $stage (train|sim)" >&2
  exit 2
  ;;
esac
cat "$out/steps.txt"
