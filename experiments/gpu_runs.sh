#!/usr/bin/env bash
# The one-GPU measurements behind the README's numbers, in calls that fit in the ten
# minutes a device command may run:
#
#   experiments/gpu_runs.sh OUT [STAGES]
#
# STAGES is a comma-separated list (default goals,train,eval,bench):
#   goals  the MJX benchmarks with an issue goal, the stages dynamic and mpc:
#   dynamic  Spot among val walls, Raibert, batch 4096 and 8192;
#   mpc    Spot, batch 4096 to 32768, at the controller's iteration budget and at 40;
#   train  kinematic PPO (GPU preset) for each ROBOT:NOISE in TRAIN_RUNS (default spot:none),
#          time-boxed to share out the time the call has left; the Spot run resumes when
#          FROM (a run directory of an earlier call) is given; TRAIN_ARGS adds flags of
#          legnav_jax.train to every run (e.g. "--num-epochs 4");
#   eval   each trained policy on the 1,100 val episodes, 3 seeds, once for each mode in
#          EVAL_MODES (comma-separated, default sample,mean): actions sampled from the
#          policy (Habitat's protocol, eval_RUN.json) and the policy's mean action
#          (--deterministic, brax's and legged_gym's protocol, eval_RUN_mean.json);
#   bench  the other benchmarks: the stage ppo, and kinematic;
#   ppo    end-to-end training steps/s with a gradient step's CNN / LSTM breakdown; also
#          32-step training sequences, 2 minibatches, 4 epochs (the preset has 2), and the
#          epoch/minibatch loops unrolled, and brax's MLP network in our PPO; the table
#          gives each CNN + LSTM variant's update TFLOP/s (FLOPs counted on a CPU);
#          PPO_VARIANTS (comma-separated names, default all) picks the variants;
#   brax   (not in the default list) our PPO, with our CNN + LSTM and with brax's MLP
#          network, against brax's PPO on Spot PointNav, the same 50M steps each
#          (BRAX_STEPS overrides), final success on the val episodes; the step may take
#          BRAX_TIMEOUT_S (default 420), which the train stage leaves to it.
#
# Environment: DEADLINE_S (default 560), the seconds the whole call may take; the train
# stage gets what is left of it after the stages that follow it (eval 35 s a mode, bench
# 570 s, ppo the sum of its variants' timeouts, 600 s for all, brax BRAX_TIMEOUT_S), and no
# step runs past it (each step's timeout is cut to the time left, and a step with under 20 s
# left is skipped), so the table below is always printed.
# OUT receives the run directories (checkpoints removed unless KEEP_CHECKPOINTS=1), JSON
# results and logs; a short table is printed last.
# (Tracking statistics need no GPU; their committed results come from the CPU.)
set -uo pipefail
out=${1:?usage: gpu_runs.sh OUT [STAGES]}
stages=",${2:-goals,train,eval,bench},"
deadline=${DEADLINE_S:-560}
py=${PYTHON:-python3}
mkdir -p "$out"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader || true
has() { [[ $stages == *",$1,"* ]]; }

# The ppo stage's variants of `bench ppo --num-envs 4096 --iterations 3`, each
# "NAME TIMEOUT_S FLAGS..."; the train stage reserves the sum of their timeouts.
ppo_variants=(
  "ppo 100 --breakdown"
  "ppo_seq32 80 --sequence-length 32 --breakdown"
  "ppo_2minibatches 80 --num-minibatches 2 --breakdown"
  "ppo_4epochs 90 --num-epochs 4"
  "ppo_update_unroll 90 --update-unroll"
  "ppo_sequence_unroll8 80 --sequence-unroll 8 --breakdown"
  "ppo_brax_mlp 80 --encoder flat --core mlp --core-layers 2 --separate-value"
)
if [ -n "${PPO_VARIANTS:-}" ]; then
  known=" ${ppo_variants[*]%% *} "
  IFS=, read -r -a wanted <<< "$PPO_VARIANTS"
  for w in "${wanted[@]}"; do
    if [[ $known != *" $w "* ]]; then
      echo "gpu_runs.sh: PPO_VARIANTS names '$w', not a ppo variant; the variants are:$known" >&2
      exit 2
    fi
  done
  chosen=()
  for v in "${ppo_variants[@]}"; do
    [[ ",$PPO_VARIANTS," == *",${v%% *},"* ]] && chosen+=("$v")
  done
  ppo_variants=("${chosen[@]}")
fi
ppo_s=0
for v in "${ppo_variants[@]}"; do read -r _ limit _ <<< "$v"; ppo_s=$((ppo_s + limit)); done
kinematic_s=50
IFS=, read -r -a eval_modes <<< "${EVAL_MODES:-sample,mean}"
for m in "${eval_modes[@]}"; do
  if [ "$m" != sample ] && [ "$m" != mean ]; then
    echo "gpu_runs.sh: EVAL_MODES names '$m'; the modes are sample and mean" >&2
    exit 2
  fi
done
eval_s=$((35 * ${#eval_modes[@]}))  # what the train stage leaves to each run's evals
brax_s=${BRAX_TIMEOUT_S:-420}

step() {  # step NAME TIMEOUT_S CMD...: runs CMD, logs to OUT/NAME.log, never aborts the run
  local name=$1 limit=$2
  shift 2
  local left=$((deadline - SECONDS - 10))  # 10 s for the summary
  if [ "$left" -lt 20 ]; then
    echo "$name skipped: ${left} s left of DEADLINE_S=$deadline" >> "$out/steps.txt"
    return
  fi
  [ "$limit" -gt "$left" ] && limit=$left
  local t0=$SECONDS
  timeout "$limit" "$@" > "$out/$name.log" 2>&1
  local rc=$?
  echo "$name rc=$rc $((SECONDS - t0)) s" >> "$out/steps.txt"
}

if has goals || has dynamic; then
  step bench_dynamic 220 "$py" -m legnav_jax.bench dynamic --robots spot \
    --batch-sizes 4096,8192 --out "$out/bench_dynamic.json"
fi
if has goals || has mpc; then
  step bench_mpc 330 "$py" -m legnav_jax.bench mpc --robot spot \
    --batch-sizes 4096,16384,32768 --out "$out/bench_mpc.json"
  step bench_mpc40 200 "$py" -m legnav_jax.bench mpc --robot spot --batch-sizes 4096,32768 \
    --controller-iterations 40 --controller-rho-updates 1 --out "$out/bench_mpc40.json"
fi

# TRAIN_RUNS lists the training runs, each ROBOT:NOISE (default spot:none); the time left
# for training is shared out evenly, and each run is evaluated right after it.
read -r -a runs <<< "${TRAIN_RUNS:-spot:none}"
if has train || has eval; then
  for i in "${!runs[@]}"; do
    robot=${runs[$i]%%:*}
    noise=${runs[$i]#*:}
    name="${robot}_kinematic_${noise}"
    [ "$robot:$noise" = "spot:none" ] && name=spot_kinematic  # where FROM-resumes expect it
    run_dir="$out/$name"
    if has train; then
      reserve=0
      left=$(( ${#runs[@]} - i ))
      has eval && reserve=$((reserve + eval_s * left))
      if has bench; then
        reserve=$((reserve + ppo_s + kinematic_s))
      elif has ppo; then
        reserve=$((reserve + ppo_s))
      fi
      has brax && reserve=$((reserve + brax_s))
      now=$SECONDS  # the call's seconds so far, logged so that the share can be checked
      train_s=$(( (deadline - now - reserve) / left ))
      resume=()
      if [ -n "${FROM:-}" ] && [ "$name" = spot_kinematic ]; then
        cp -r "$FROM" "$run_dir" && resume=(--resume)
      fi
      if [ "$train_s" -gt 90 ]; then
        minutes=$(python3 -c "print(round(($train_s - 45) / 60, 2))")
        echo "train $name: $minutes min of training at ${now} s (${resume[*]:-new run})" \
          >> "$out/steps.txt"
        step "train_$name" "$train_s" "$py" -m legnav_jax.train --robot "$robot" \
          --noise "$noise" --preset gpu --total-steps 3000000000 --max-minutes "$minutes" \
          --run-dir "$run_dir" --checkpoint-every 50 --print-every 5 "${resume[@]}" \
          ${TRAIN_ARGS:-}
      else
        echo "train $name: skipped, only $train_s s left" >> "$out/steps.txt"
      fi
    fi
    if has eval; then
      for m in "${eval_modes[@]}"; do
        suffix='' mode_flags=()
        [ "$m" = mean ] && suffix=_mean mode_flags=(--deterministic)
        step "eval_$name$suffix" 60 "$py" -m legnav_jax.eval --checkpoint "$run_dir" \
          --seeds 3 "${mode_flags[@]}" --out "$out/eval_$name$suffix.json"
      done
    fi
  done
fi

if has bench || has ppo; then
  for v in "${ppo_variants[@]}"; do
    read -r name limit flags <<< "$v"
    # shellcheck disable=SC2086  # flags: several words
    step "bench_$name" "$limit" "$py" -m legnav_jax.bench ppo --num-envs 4096 --iterations 3 \
      $flags --out "$out/bench_$name.json"
  done
fi
if has bench; then
  step bench_kinematic "$kinematic_s" "$py" -m legnav_jax.bench kinematic \
    --batch-sizes 131072,524288 --resolutions 32x24,64x48 --out "$out/bench_kinematic.json"
fi

if has brax; then
  step bench_brax "$brax_s" "$py" -m legnav_jax.bench brax_ppo --robot spot \
    --total-steps "${BRAX_STEPS:-50000000}" --num-envs 4096 --out "$out/bench_brax.json"
fi

echo "=== steps"; cat "$out/steps.txt" 2> /dev/null
ppo_names=()
for v in "${ppo_variants[@]}"; do ppo_names+=("${v%% *}"); done
for b in dynamic mpc mpc40 "${ppo_names[@]}" kinematic brax; do
  [ -e "$out/bench_$b.log" ] && echo "=== $b" && tail -n 6 "$out/bench_$b.log" | cut -c1-400
done
# The update's TFLOP/s of each ppo variant, from the FLOPs that `bench ppo --preset gpu
# --count-only` counted on a CPU (minibatches and sequence length change them by < 0.01%).
counts=experiments/results/bench_ppo_pointnav_flops_gpu_cpu_cpu.json
if compgen -G "$out/bench_ppo*.json" > /dev/null && [ -e "$counts" ]; then
  echo "=== update TFLOP/s (FLOPs from $counts)"
  python3 - "$counts" "$out"/bench_ppo*.json <<'EOF'
import json
import sys

count = json.load(open(sys.argv[1]))["rows"][0]
same = ("num_envs", "rollout_length", "core_size")
# Network fields that rows written before they existed lack: those rows had the default.
network = {"core": "lstm", "encoder": "cnn", "core_layers": 1, "separate_value": False}
for path in sys.argv[2:]:
    for r in json.load(open(path))["rows"]:
        if any(r[k] != count[k] for k in same) or any(
                r.get(k, v) != count.get(k, v) for k, v in network.items()):
            continue
        update_s = r["iteration_s"] - r["num_envs"] * r["rollout_length"] / r["rollout_steps_per_s"]
        tflop = count["update_tflop"] / count["num_epochs"] * r["num_epochs"]
        print(f"{path.rsplit('/', 1)[-1]}: {r['train_steps_per_s']:,.0f} steps/s, update "
              f"{update_s:.3f} s at {tflop / update_s:.1f} TFLOP/s")
EOF
fi
for log in "$out"/train_*.log; do
  [ -e "$log" ] || continue
  echo "=== $(basename "$log" .log)"
  grep '^\[' "$log" | awk 'NR % 3 == 0' | tail -n 8
  grep -v '^\[' "$log" | tail -n 3 | cut -c1-400
done
for log in "$out"/eval_*.log; do
  [ -e "$log" ] && echo "=== $(basename "$log" .log)" && tail -n 8 "$log"
done
# Checkpoints are deep folders of many files; a machine that returns only a limited number
# of shallow files would drop the metrics with them. KEEP_CHECKPOINTS=1 keeps them.
if [ "${KEEP_CHECKPOINTS:-0}" != 1 ]; then
  find "$out" -type d -name checkpoints -prune -exec rm -rf {} +
fi
# The machine returns at most 8 files, 2 folders down: the run directories (metrics.jsonl,
# TensorBoard events) and the logs (their ends are printed above) travel as one archive,
# runs.tar.gz, beside steps.txt and the JSON results.
packed=$(cd "$out" && find . -mindepth 1 -maxdepth 1 \( -type d -o -name '*.log' \) -printf '%f\n')
if [ -n "$packed" ]; then
  # shellcheck disable=SC2086
  (cd "$out" && tar czf runs.tar.gz $packed && rm -rf $packed)
fi
exit 0
