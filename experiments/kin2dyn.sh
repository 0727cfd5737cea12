#!/usr/bin/env bash
# kin2dyn: the MJX backend as the "measured" robot (issue: measured data, part 6).
#
#   experiments/kin2dyn.sh OUT [ROBOT=spot] [CONTROLLER=raibert] [SEEDS=3] [MINUTES=20]
#
# 1. collect a log of the dynamic backend under piecewise-random commands;
# 2. analyse it against the plain kinematic simulator (--base none): report + model.json;
# 3. train kinematic policies with the base model and with the extended model (SEEDS each,
#    MINUTES of wall clock each, on whatever device JAX finds);
# 4. evaluate every policy in the kinematic and in the dynamic backend, with 95%
#    confidence intervals, and write OUT/summary.json and a table per model.
#
# Environment:
#   MODEL=path/model.json  skip 1-2 and use this extended model (e.g. a committed one);
#   EVAL_ARGS              eval flags (default "--seeds 3", the val episodes); a CPU-sized
#                          study uses e.g. "--split train --num-episodes 60 --seeds 1".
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

for seed in $(seq 0 $((seeds - 1))); do
  for name in base extended; do
    noise=$([ "$name" = base ] && echo none || echo "$model")
    run="$out/${name}_s$seed"
    if [ ! -d "$run/checkpoints" ]; then
      "$py" -m legnav_jax.train --robot "$robot" --noise "$noise" --seed "$seed" \
        --max-minutes "$minutes" --total-steps 10000000000 --run-dir "$run" --print-every 20
    fi
    for sim in kinematic dynamic; do
      [ -e "$run/eval_$sim.json" ] && continue
      "$py" -m legnav_jax.eval --checkpoint "$run" --sim "$sim" --controller "$controller" \
        "${eval_args[@]}" --out "$run/eval_$sim.json"
    done
  done
done

"$py" - "$out" "$seeds" <<'EOF'
import json, sys
import numpy as np
from legnav_jax import eval as eval_lib

out, seeds = sys.argv[1], int(sys.argv[2])
summary = {}
for name in ("base", "extended"):
    for sim in ("kinematic", "dynamic"):
        reports = [json.load(open(f"{out}/{name}_s{s}/eval_{sim}.json")) for s in range(seeds)]
        row = {"per_seed": {}}
        for metric in ("success", "spl", "fell", "collisions"):
            if metric not in reports[0]["metrics"]:
                continue
            # Pool the episodes of all training seeds: each report's per-seed means times n.
            n = sum(r["metrics"][metric]["n"] for r in reports)
            mean = sum(r["metrics"][metric]["mean"] * r["metrics"][metric]["n"]
                       for r in reports) / n
            seed_means = [r["metrics"][metric]["mean"] for r in reports]
            entry = {"mean": mean, "n": n, "per_training_seed": seed_means,
                     "seed_std": float(np.std(seed_means, ddof=1)) if seeds > 1 else 0.0}
            if metric in ("success", "fell"):
                entry["ci95"] = list(eval_lib.wilson_interval(mean * n, n))
            row[metric] = entry
        summary[f"{name}/{sim}"] = row
json.dump(summary, open(f"{out}/summary.json", "w"), indent=2)
print(f"{'policy / evaluated in':<22}{'success':>9}{'95% CI':>17}{'SPL':>7}{'fell':>7}"
      f"   per-seed success")
for key, row in summary.items():
    s = row["success"]
    seeds_text = " ".join(f"{v:.2f}" for v in s["per_training_seed"])
    fell = row.get("fell", {}).get("mean", float("nan"))
    print(f"{key:<22}{s['mean']:>9.3f}  [{s['ci95'][0]:.3f}, {s['ci95'][1]:.3f}]"
          f"{row['spl']['mean']:>7.3f}{fell:>7.3f}   {seeds_text}")
EOF
