#!/usr/bin/env bash
# One GPU call (device tool, carry .whl): the safety advisor for A1 end to end: MJX rollouts
# of the RMA walking policy among obstacles, the four heads trained, held-out metrics.
#   EPISODES, BATCH (episodes per jitted rollout), STEPS (0.01 s), ITERS (per head),
#   HEAD_BATCH, CONTROLLER, RMA (weights file), ROBOT: sizes and choices.
#   OUT: where the log, metrics JSON, weights and a tar of the checkpoints go (5 files).
set -uo pipefail
OUT=${OUT:-out}; ROBOT=${ROBOT:-a1}; CONTROLLER=${CONTROLLER:-rma}
RMA=${RMA:-experiments/results/rma_a1_h100/rma_policy.msgpack}
EPISODES=${EPISODES:-4096}; BATCH=${BATCH:-2048}; STEPS=${STEPS:-1000}
ITERS=${ITERS:-6000}; HEAD_BATCH=${HEAD_BATCH:-1000}; LIMIT=${LIMIT:-450}
mkdir -p $OUT
source "$(dirname "$0")/wheels.sh"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null
python3 -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())"
start=$(date +%s)
RUN=/tmp/advisor_$ROBOT
rm -rf $RUN
timeout $LIMIT python3 -m legnav_jax.safety train --robot $ROBOT --controller $CONTROLLER \
  --rma-weights "$RMA" --episodes $EPISODES --collect-batch $BATCH --steps $STEPS \
  --iterations $ITERS --batch-size $HEAD_BATCH --run-dir $RUN \
  --out $OUT/advisor_${ROBOT}_metrics.json > $OUT/advisor_$ROBOT.log 2>&1
rc=$?
echo "advisor train rc=$rc wall=$(( $(date +%s) - start )) s"
[ -f $RUN/advisor.msgpack ] && cp $RUN/advisor.msgpack $OUT/advisor_$ROBOT.msgpack
[ -d $RUN ] && tar -C /tmp -czf $OUT/advisor_${ROBOT}_checkpoints.tgz advisor_$ROBOT
grep -E "error|Error|warning" $OUT/advisor_$ROBOT.log | tail -5
# The short table is the log's last lines.
tail -8 $OUT/advisor_$ROBOT.log
