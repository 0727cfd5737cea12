#!/usr/bin/env bash
# kin2dyn: the MJX backend as the "measured" robot (issue: measured data, part 6).
#
#   experiments/kin2dyn.sh OUT [ROBOT=spot] [CONTROLLER=raibert] [SEEDS=3] [MINUTES=20]
#
# 1. collect a log of the dynamic backend under piecewise-random commands;
# 2. analyse it against the plain kinematic simulator (--base none): report + model.json;
# 3. train kinematic policies with the base model and with the extended model (SEEDS each,
#    MINUTES of wall clock each, on whatever device JAX finds);
# 4. evaluate every policy in the dynamic backend on the val episodes (3 eval seeds),
#    with 95% confidence intervals, and print success / SPL per model.
set -euo pipefail
out=${1:?usage: kin2dyn.sh OUT [ROBOT] [CONTROLLER] [SEEDS] [MINUTES]}
robot=${2:-spot}
controller=${3:-raibert}
seeds=${4:-3}
minutes=${5:-20}
py=${PYTHON:-python3}
mkdir -p "$out"

"$py" -m legnav_jax.discrepancy collect --robot "$robot" --controller "$controller" \
  --episodes 256 --steps 30 --out "$out/log.csv"
"$py" -m legnav_jax.discrepancy analyze "$out/log.csv" --base none --out "$out/analysis"

for seed in $(seq 0 $((seeds - 1))); do
  for model in none "$out/analysis/model.json"; do
    name=$([ "$model" = none ] && echo base || echo extended)
    run="$out/${name}_s$seed"
    "$py" -m legnav_jax.train --robot "$robot" --noise "$model" --seed "$seed" \
      --max-minutes "$minutes" --total-steps 10000000000 --run-dir "$run" --print-every 20
    "$py" -m legnav_jax.eval --checkpoint "$run" --sim dynamic --controller "$controller" \
      --seeds 3 --out "$run/eval_dynamic.json"
  done
done

"$py" - "$out" "$seeds" <<'EOF'
import json, sys
out, seeds = sys.argv[1], int(sys.argv[2])
for name in ("base", "extended"):
    for seed in range(seeds):
        m = json.load(open(f"{out}/{name}_s{seed}/eval_dynamic.json"))["metrics"]
        print(f"{name:9} seed {seed}: success {m['success']['mean']:.3f} "
              f"[{m['success']['ci95'][0]:.3f}, {m['success']['ci95'][1]:.3f}]  "
              f"SPL {m['spl']['mean']:.3f} [{m['spl']['ci95'][0]:.3f}, {m['spl']['ci95'][1]:.3f}]")
EOF
