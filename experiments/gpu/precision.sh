#!/usr/bin/env bash
# One GPU call (device tool, carry .whl), under 9 minutes on one H100: the network's
# precision (issue 61), float32 against tf32 (JAX's default on an H100) and bf16.
#   1. bench ppo, GPU preset, ENVS_A (4096) envs in PRECISIONS_A (tf32,float32,bf16), with
#      --flops and one --profile'd iteration per precision (top-10 kernels printed and in
#      the JSON; the Perfetto traces in traces.tar.gz);
#   2. bench ppo at ENVS_B (16384) envs in PRECISIONS_B (tf32,bf16: float32 as well does
#      not fit the 9 minutes with the rest), with --flops;
#   3. learning parity: Spot, GPU preset, seed 0, PARITY_STEPS env steps (30M) in each of
#      PARITY (float32,bf16), then the val split with one seed of sampled actions.
# STAGES (bench,parity) picks stages; e.g. STAGES=parity PARITY_STEPS=150000000 fits alone.
# DEADLINE_S (520): no step runs past it (each step's timeout is cut to the time left and a
# step with under 20 s left is skipped), so the table is always printed last.
# BENCH_FLAGS / TRAIN_FLAGS / EVAL_FLAGS are appended to those commands (later flags win:
# a CPU check shrinks everything with them); PYTHON (python3) runs them; NO_WHEELS=1 skips
# installing the carried wheels (.whl/*.whl, for the device machine's Python).
# OUT gets at most 8 files: bench_ppo_A.json, bench_ppo_B.json, parity_<P>.json (x2),
# traces.tar.gz, logs.tar.gz (every step's log and the runs' metrics.jsonl), summary.txt.
set -uo pipefail
OUT=${OUT:-out}; py=${PYTHON:-python3}
deadline=${DEADLINE_S:-520}; stages=",${STAGES:-bench,parity},"
ENVS_A=${ENVS_A:-4096}; ENVS_B=${ENVS_B:-16384}
PRECISIONS_A=${PRECISIONS_A:-tf32,float32,bf16}; PRECISIONS_B=${PRECISIONS_B:-tf32,bf16}
PARITY=${PARITY:-float32,bf16}; PARITY_STEPS=${PARITY_STEPS:-30000000}
BENCH_FLAGS=${BENCH_FLAGS:-}; TRAIN_FLAGS=${TRAIN_FLAGS:-}; EVAL_FLAGS=${EVAL_FLAGS:-}
start=$(date +%s)
work=$(mktemp -d /tmp/precision.XXXXXX); logs=$work/logs; runs=$work/runs
mkdir -p "$OUT" "$logs" "$runs"
if [ -z "${NO_WHEELS:-}" ] && compgen -G ".whl/*.whl" > /dev/null; then
  $py -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl
  export PYTHONPATH=/tmp/site:$PWD
fi
export PYTHONUNBUFFERED=1
# Programs compiled by one step (the bench's 4096-env iterations) are reused by the next
# (the parity runs train the same programs).
export JAX_COMPILATION_CACHE_DIR=$work/jax_cache JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=1
nvidia-smi --query-gpu=name,memory.total,clocks.max.sm --format=csv,noheader || true
$py -c "import jax; print('jax', jax.__version__, jax.devices())"
has() { [[ $stages == *",$1,"* ]]; }
source "$(dirname "$0")/steps.sh"

if has bench; then
  echo "=== bench ppo, $ENVS_A envs: $PRECISIONS_A ==="
  step bench_a 230 $py -m legnav_jax.bench ppo --preset gpu --num-envs "$ENVS_A" \
    --precision "$PRECISIONS_A" --flops --iterations 3 --profile "$work/traces" \
    --out "$OUT/bench_ppo_A.json" $BENCH_FLAGS
  echo "=== bench ppo, $ENVS_B envs: $PRECISIONS_B ==="
  step bench_b 170 $py -m legnav_jax.bench ppo --preset gpu --num-envs "$ENVS_B" \
    --precision "$PRECISIONS_B" --flops --iterations 2 --out "$OUT/bench_ppo_B.json" $BENCH_FLAGS
fi

if has parity; then
  IFS=, read -r -a parity <<< "$PARITY"
  for p in "${parity[@]}"; do
    echo "=== parity: train $PARITY_STEPS steps in $p, then val ==="
    # --max-minutes stops the run (with a checkpoint) before the step's timeout would.
    left=$(( deadline - ($(date +%s) - start) - 15 - 45 ))
    (( left > 150 )) && left=150
    minutes=$($py -c "print(max(0.2, ($left - 35) / 60))")
    step "train_$p" "$left" $py -m legnav_jax.train --robot spot --preset gpu --seed 0 \
      --precision "$p" --total-steps "$PARITY_STEPS" --max-minutes "$minutes" \
      --print-every 20 --run-dir "$runs/parity_$p" $TRAIN_FLAGS \
      && step "eval_$p" 45 $py -m legnav_jax.eval --checkpoint "$runs/parity_$p" \
        --split val --seeds 1 --out "$OUT/parity_$p.json" $EVAL_FLAGS
  done
fi

# At most 8 files under OUT: the traces (Perfetto only if everything is too large) and
# the logs as one archive each.
if [ -d "$work/traces" ]; then
  tar -czf "$OUT/traces.tar.gz" -C "$work" traces
  if (( $(stat -c %s "$OUT/traces.tar.gz") > 15 * 1024 * 1024 )); then
    (cd "$work" && find traces -name 'perfetto_trace.json.gz' -print0 \
      | tar -czf "$OUT/traces.tar.gz" --null -T -)
  fi
  if (( $(stat -c %s "$OUT/traces.tar.gz") > 15 * 1024 * 1024 )); then
    rm "$OUT/traces.tar.gz"; steps_log+=("traces.tar.gz left out: over 15 MiB")
  fi
fi
for p in ${PARITY//,/ }; do
  [ -f "$runs/parity_$p/metrics.jsonl" ] && cp "$runs/parity_$p/metrics.jsonl" "$logs/metrics_$p.jsonl"
done
tar -czf "$OUT/logs.tar.gz" -C "$work" logs
{
  echo "=== steps ==="
  printf '%s\n' "${steps_log[@]}"
  $py experiments/gpu/precision_summary.py "$OUT" "$runs" ${PARITY//,/ }
  echo "total $(( $(date +%s) - start )) s"
} | tee "$OUT/summary.txt"
rm -rf "$work"
