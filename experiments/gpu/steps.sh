# Sourced by the GPU scripts that cut their steps to a deadline (precision.sh,
# mjx_speed.sh). The script sets `deadline` (s), `start` (its `date +%s`) and `logs` (a
# folder) first; STEP_TAIL (45) lines of each step's log are shown, without the lines
# matching STEP_HIDE (JSON rows: '^\{').
steps_log=()

# step NAME LIMIT_S CMD...: CMD under timeout min(LIMIT_S, time left - 15 s), its output
# in $logs/NAME.log and tailed here; skipped with under 20 s left. Each step's outcome is
# appended to steps_log.
step() {
  local name=$1 limit=$2; shift 2
  local left=$(( deadline - ($(date +%s) - start) - 15 ))
  (( limit > left )) && limit=$left
  if (( limit < 20 )); then steps_log+=("$name skipped (${left} s left)"); return 1; fi
  local t0=$(date +%s)
  timeout "$limit" "$@" > "$logs/$name.log" 2>&1
  local rc=$?
  steps_log+=("$name rc=$rc ${limit} s allowed, $(( $(date +%s) - t0 )) s taken")
  grep -vE "${STEP_HIDE:-^\{}" "$logs/$name.log" | tail -n "${STEP_TAIL:-45}"
  return $rc
}
