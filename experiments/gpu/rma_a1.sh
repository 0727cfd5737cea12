#!/usr/bin/env bash
# One GPU call (device tool, carry .whl): RMA for A1 end to end, then its tracking table.
#   P1/P2: phase budgets in minutes; OUT: where logs, weights and JSON go.
set -uo pipefail
OUT=${OUT:-out}; P1=${P1:-4.5}; P2=${P2:-1.3}; ROBOT=${ROBOT:-a1}
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site .whl/*.whl
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
python3 -c "import jax, mujoco; from mujoco import mjx; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"
start=$(date +%s)
timeout $(python3 -c "print(int(60*($P1+$P2)+150))") python3 -m legnav_jax.rma train --robot $ROBOT \
  --phase1-minutes $P1 --phase2-minutes $P2 --run-dir $OUT/rma_$ROBOT > $OUT/rma_$ROBOT.log 2>&1
echo "rma train rc=$? wall=$(( $(date +%s) - start )) s"
grep -E "iteration|phase|error|Error" $OUT/rma_$ROBOT.log | tail -25
if [ -f $OUT/rma_$ROBOT/rma_policy.msgpack ]; then
  timeout 150 python3 -m legnav_jax.bench rma_tracking --robot $ROBOT \
    --rma $OUT/rma_$ROBOT/rma_policy.msgpack --controllers "" --episodes 32 --seconds 20 \
    --out $OUT/rma_tracking_${ROBOT}_learned_gpu.json 2>&1 | tail -40
fi
