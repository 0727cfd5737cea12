#!/usr/bin/env bash
# The one-GPU measurements behind the README's numbers, in one call that fits in ten
# minutes of an H100/H200:
#
#   experiments/gpu_runs.sh OUT [all|bench]
#
# ``bench`` runs only step 3 (about 4 minutes), for a short device budget.
#
# 1. tracking statistics of both controllers for the three robots (1,000 commands each;
#    not timed, so they run in the background while the policy trains);
# 2. Spot kinematic PPO, time-boxed to TRAIN_MINUTES (default 2), then its val eval;
# 3. benchmarks, each alone on the GPU: dynamic (Spot among val walls), mpc, ppo, kinematic.
#
# OUT receives run directories, JSON results and logs; a short table is printed last.
set -uo pipefail
out=${1:?usage: gpu_runs.sh OUT [all|bench]}
stage=${2:-all}
train_minutes=${TRAIN_MINUTES:-2}
mkdir -p "$out/tracking"
py=${PYTHON:-python3}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true

step() {  # step NAME TIMEOUT_S CMD...: runs CMD, logs to OUT/NAME.log, never aborts the run
  local name=$1 limit=$2
  shift 2
  local t0=$SECONDS
  timeout "$limit" "$@" > "$out/$name.log" 2>&1
  local rc=$?
  echo "$name rc=$rc $((SECONDS - t0)) s" >> "$out/steps.txt"
}

if [ "$stage" = all ]; then
# 1. Tracking, in the background with a small share of GPU memory each.
for robot in a1 aliengo spot; do
  for controller in raibert mpc; do
    XLA_PYTHON_CLIENT_PREALLOCATE=false step "tracking_${robot}_${controller}" 200 \
      "$py" -m legnav_jax.control.tracking --robot "$robot" --controller "$controller" \
      --num-commands 1000 --batch 1000 --out "$out/tracking" &
    sleep 1
  done
done

# 2. Training and evaluation.
train_limit=$(python3 -c "print(int(60 * $train_minutes) + 60)")
XLA_PYTHON_CLIENT_MEM_FRACTION=0.6 step train_spot "$train_limit" \
  "$py" -m legnav_jax.train --robot spot --preset gpu --total-steps 3000000000 \
  --max-minutes "$train_minutes" --run-dir "$out/spot_kinematic" --checkpoint-every 100 \
  --print-every 10
wait  # the tracking jobs, before anything is timed
step eval_spot 60 "$py" -m legnav_jax.eval --checkpoint "$out/spot_kinematic" --seeds 3 \
  --out "$out/eval_spot_kinematic.json"
fi

# 3. Benchmarks, the issues' goals first.
step bench_dynamic 100 "$py" -m legnav_jax.bench dynamic --robots spot --batch-sizes 4096 \
  --out "$out/bench_dynamic.json"
step bench_mpc 50 "$py" -m legnav_jax.bench mpc --robot spot --batch-sizes 4096 \
  --out "$out/bench_mpc.json"
step bench_ppo 50 "$py" -m legnav_jax.bench ppo --num-envs 4096 --iterations 2 \
  --out "$out/bench_ppo.json"
step bench_kinematic 40 "$py" -m legnav_jax.bench kinematic --batch-sizes 131072,524288 \
  --resolutions 32x24,64x48 --out "$out/bench_kinematic.json"

echo "=== steps"; cat "$out/steps.txt"
[ "$stage" = all ] && echo "=== train" && grep -v '^\[' "$out/train_spot.log" | tail -n 3
[ "$stage" = all ] && grep '^\[' "$out/train_spot.log" | awk 'NR % 4 == 0' | tail -n 10
[ "$stage" = all ] && echo "=== eval" && tail -n 8 "$out/eval_spot.log"
for b in dynamic mpc ppo kinematic; do echo "=== $b"; tail -n 6 "$out/bench_$b.log"; done
for f in "$out"/tracking_*.log; do [ -e "$f" ] || continue; echo "=== $f"; tail -n 2 "$f"; done
