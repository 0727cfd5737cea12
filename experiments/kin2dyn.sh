#!/usr/bin/env bash
# kin2dyn: the MJX backend as the "measured" robot (issue: measured data, part 6).
#
#   experiments/kin2dyn.sh OUT [ROBOT=spot] [CONTROLLER=raibert] [SEEDS=3] [MINUTES=20]
#
# 1. collect a log of the dynamic backend under piecewise-random commands;
# 2. analyse it against the plain kinematic simulator (--base none): report + model.json;
# 3. train kinematic policies with the base model and with the extended model (SEEDS each,
#    MINUTES of wall clock each, on whatever device JAX finds), and on request with
#    collision falls (VARIANTS below);
# 4. evaluate every policy in the kinematic and in the dynamic backend, with 95%
#    confidence intervals; experiments/kin2dyn_summary.py pools the training seeds into
#    OUT/summary.json, a table and OUT/summary.png.
#
# Environment:
#   MODEL=path/model.json  skip 1-2 and use this extended model (e.g. a committed one);
#   EVAL_ARGS              eval flags (default "--seeds 3", the val episodes); a CPU-sized
#                          study uses e.g. "--split train --num-episodes 60 --seeds 1".
#   VARIANTS               the policies to train (default "base extended"); "contact" is
#                          the base model plus a fall with probability FALL_PROB on every
#                          step with a collision, "extended_contact" the extended model
#                          plus those falls (FALL_PROB from experiments/fall_contact.py);
#   STEPS                  train for this many steps instead of MINUTES of wall clock
#                          (a fixed budget, for comparing with runs on a loaded machine).
# A policy whose run directory already holds a checkpoint is not trained again, and an
# existing eval JSON is kept, so an interrupted study continues where it stopped.
set -euo pipefail
out=${1:?usage: kin2dyn.sh OUT [ROBOT] [CONTROLLER] [SEEDS] [MINUTES]}
robot=${2:-spot}
controller=${3:-raibert}
seeds=${4:-3}
minutes=${5:-20}
py=${PYTHON:-python3}
read -r -a eval_args <<< "${EVAL_ARGS:---seeds 3}"
mkdir -p "$out"

model=${MODEL:-}
if [ -z "$model" ]; then
  "$py" -m legnav_jax.discrepancy collect --robot "$robot" --controller "$controller" \
    --episodes 256 --steps 30 --out "$out/log.csv"
  "$py" -m legnav_jax.discrepancy analyze "$out/log.csv" --base none --out "$out/analysis"
  model="$out/analysis/model.json"
fi

read -r -a variants <<< "${VARIANTS:-base extended}"
if [ -n "${STEPS:-}" ]; then budget=(--total-steps "$STEPS")
else budget=(--max-minutes "$minutes" --total-steps 10000000000); fi

for seed in $(seq 0 $((seeds - 1))); do
  for name in "${variants[@]}"; do
    case $name in
      base) flags=(--noise none) ;;
      extended) flags=(--noise "$model") ;;
      contact) flags=(--noise none --collision-fall-prob "${FALL_PROB:?contact needs FALL_PROB}") ;;
      extended_contact) flags=(--noise "$model" --collision-fall-prob "${FALL_PROB:?}") ;;
      *) echo "unknown variant $name (base, extended, contact, extended_contact)" >&2; exit 2 ;;
    esac
    run="$out/${name}_s$seed"
    if [ ! -d "$run/checkpoints" ]; then
      "$py" -m legnav_jax.train --robot "$robot" "${flags[@]}" --seed "$seed" \
        "${budget[@]}" --run-dir "$run" --print-every 20
    fi
    for sim in kinematic dynamic; do
      [ -e "$run/eval_$sim.json" ] && continue
      "$py" -m legnav_jax.eval --checkpoint "$run" --sim "$sim" --controller "$controller" \
        "${eval_args[@]}" --out "$run/eval_$sim.json"
    done
  done
done

"$py" "$(dirname "$0")/kin2dyn_summary.py" "$out" "$seeds" "${variants[@]}"
