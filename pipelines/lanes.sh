# Sourced by the pipelines: run independent stages JOBS at a time, each with cores/JOBS threads.
#
# JOBS=1 (default) runs every stage in the foreground, one after the other. JOBS=N runs up to N in the
# background, each with its output in $LOGS/<name>.log; a failed one stops the script with its exit
# code. On a 2-core CPU two single-thread processes train 2.06x as many rays/s as one and one 2-thread
# process 0.81x (bench/threads.py, docs/RESULTS.md). Needs LOGS set before it is sourced.
JOBS="${JOBS:-1}"
[[ "$JOBS" =~ ^[1-9][0-9]*$ ]] || { echo "JOBS must be a positive integer, got '$JOBS'" >&2; exit 2; }
if (( JOBS > 1 )); then
  if (( BASH_VERSINFO[0] * 100 + BASH_VERSINFO[1] < 501 )); then
    echo "JOBS=$JOBS needs bash 5.1 or later (this is $BASH_VERSION): use JOBS=1, or a newer bash" >&2
    exit 2
  fi
  CORES="$(nproc 2>/dev/null || echo "$JOBS")"
  export OMP_NUM_THREADS="${OMP_NUM_THREADS:-$(( CORES / JOBS > 0 ? CORES / JOBS : 1 ))}"
  mkdir -p "$LOGS"
  trap 'kill $(jobs -p) 2>/dev/null || true' EXIT
fi
lanes_start=$(date +%s)
stage() { echo; echo "== [$(( $(date +%s) - lanes_start )) s] $*"; }
# Every launched stage is waited for by its pid, so none is lost when two finish at once or one fails
# before the next launch (`wait -n -p`, bash 5.1 or later).
LANE_PIDS=()
reap() {  # wait for one background stage; a failed one stops the script with its exit code
  local pid="" status=0 keep=() p
  wait -n -p pid "${LANE_PIDS[@]}" || status=$?
  for p in "${LANE_PIDS[@]}"; do [[ "$p" == "$pid" ]] || keep+=("$p"); done
  LANE_PIDS=("${keep[@]}")
  if (( status != 0 )); then
    echo "a stage failed (exit $status): see the logs in $LOGS" >&2
    exit "$status"
  fi
}
launch() {  # launch NAME CMD...: run CMD now (JOBS=1), or in the background when a lane is free
  local name="$1"; shift
  if (( JOBS <= 1 )); then "$@"; return; fi
  while (( ${#LANE_PIDS[@]} >= JOBS )); do reap; done
  "$@" > "$LOGS/$name.log" 2>&1 &
  LANE_PIDS+=("$!")
}
drain() {  # wait for every background stage of the group
  while (( ${#LANE_PIDS[@]} > 0 )); do reap; done
}
