#!/usr/bin/env bash
# From nothing to a Table-1-shaped report: small datasets -> pretrain -> transfer -> evaluate -> report.
#
#   bash pipelines/quickstart.sh                 # PRESET=quick (default): <= 10 min on a 2-core CPU
#   PRESET=smoke bash pipelines/quickstart.sh    # seconds per stage: proves the wiring (CI)
#   GRASPNERF_HOME=/tmp/gn bash pipelines/quickstart.sh   # where datasets, runs and the report go
#
# Every stage skips work whose output already exists with identical inputs and config (and says so),
# so a second run takes seconds. FORCE=1 redoes the training and evaluation stages.
# Columns filled: single-grasp x {no-NeRF, single-NeRF}, and multi-grasp x no-NeRF with the best Θ
# measured on a CPU (`cpu-fused`: all three views fused, trained on 20 episodes of set B); rows: so (and
# mo-A at PRESET=quick); plus the random baseline (best initial candidate by Θ). Last, the shipped general
# model (no training) on fresh mo-A scenes from a seed that nothing here trains or tunes on
# (`gen-scenes --set A --split test --seed 11`, 128x160), in its own table at the end of the report.
set -euo pipefail
# On a shared CPU, OpenMP threads that spin while waiting make torch up to 10x slower whenever
# another process is busy (measured in docs/EVALUATION.md); passive waiting costs nothing when idle.
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"

PRESET="${PRESET:-quick}"
HOME_DIR="${GRASPNERF_HOME:-./quickstart-out}"
G="${GRASPNERF:-graspnerf}"
export GRASPNERF_DATASETS="$HOME_DIR/datasets"
RUNS="$HOME_DIR/runs"
FORCE_FLAG=()
[[ "${FORCE:-0}" == "1" ]] && FORCE_FLAG=(--force)

case "$PRESET" in
  smoke) # wiring only: tiny data, a few steps
    TRAIN_EP=4; TRAIN_B=1; TEST_SO=2; TASKS=(single-test); FRESH_EP=1; FRESH_SCENES=(--scenes 0)
    PRETRAIN=(--preset smoke); TRANSFER=(--preset smoke --override epochs=1); TRANSFER_FROZEN=("${TRANSFER[@]}")
    TRANSFER_FUSED=(--preset cpu-fused --override epochs=1 --override eval_every_epochs=1)
    EVAL=(--preset smoke --candidates 256) ;;
  quick) # real numbers in minutes on a CPU: the smoke-sized network, trained for longer
    TRAIN_EP=20; TRAIN_B=20; TEST_SO=6; TASKS=(single-test multi-A-test); FRESH_EP=4; FRESH_SCENES=()
    # The `quick` presets are in graspnerf_cli/presets.py (`graspnerf pretrain --help` lists them):
    # pretrain 1500 steps with held-out PSNR only at the end; the frozen head 40 epochs; no-NeRF is the
    # ViT-free CNN Θ with near-surface negatives (`quick-nonerf`, the better of the two measured at
    # this scale: docs/RESULTS.md); the multi-grasp model is `cpu-fused` as it is (3000
    # steps at most; 2700 on these 90 training scenes); evaluation: the cpu preset with 4096 candidates.
    PRETRAIN=(--preset quick)
    TRANSFER_FROZEN=(--preset quick)
    TRANSFER=(--preset quick-nonerf)
    TRANSFER_FUSED=(--preset cpu-fused)
    EVAL=(--preset quick) ;;
  *) echo "unknown PRESET=$PRESET (use quick or smoke)" >&2; exit 2 ;;
esac
GEN=(--image-size 64x80 --shard-size 50)
start=$(date +%s)
stage() { echo; echo "== $*"; }

stage "datasets"
"$G" gen-scenes --set single --episodes "$TRAIN_EP" --split train "${GEN[@]}"
"$G" gen-scenes --set B --episodes "$TRAIN_B" --split train "${GEN[@]}"
"$G" gen-scenes --set single --episodes "$TEST_SO" --split test "${GEN[@]}"
if [[ " ${TASKS[*]} " == *" multi-A-test "* ]]; then
  "$G" gen-scenes --set A --episodes 1 --split test "${GEN[@]}"
fi

# The fused transfer needs none of the NeRF stages: on a CPU with 2 or more cores it runs in the
# background beside them, each half of the cores (PARALLEL=0 runs everything one after the other).
CORES="$(nproc 2>/dev/null || echo 1)"
fused_cmd=("$G" transfer --backbone none --data multi-B-train --out "$RUNS/grasp/multi-none" "${TRANSFER_FUSED[@]}" "${FORCE_FLAG[@]}")
fused_pid=""
if [[ "${PARALLEL:-1}" == "1" && "$CORES" -ge 2 && -z "${OMP_NUM_THREADS:-}" ]]; then
  mkdir -p "$HOME_DIR/logs"
  fused_log="$HOME_DIR/logs/transfer-multi-none.log"
  echo "(the multi-grasp transfer, cpu-fused on set B, starts in the background: log $fused_log)"
  OMP_NUM_THREADS=$(( CORES / 2 )) "${fused_cmd[@]}" > "$fused_log" 2>&1 &
  fused_pid=$!
  trap '[[ -n "$fused_pid" ]] && kill "$fused_pid" 2>/dev/null || true' EXIT
  export OMP_NUM_THREADS=$(( CORES - CORES / 2 ))
fi

stage "pretrain single-NeRF"
"$G" pretrain --data single-train --out "$RUNS/nerf/single" "${PRETRAIN[@]}" "${FORCE_FLAG[@]}"

stage "transfer single-grasp on single-NeRF and on no-NeRF"
"$G" transfer --backbone "$RUNS/nerf/single" --data single-train --out "$RUNS/grasp/single-single" \
  "${TRANSFER_FROZEN[@]}" "${FORCE_FLAG[@]}"
"$G" transfer --backbone none --data single-train --out "$RUNS/grasp/single-none" "${TRANSFER[@]}" "${FORCE_FLAG[@]}"

# Everything that needs no fused model is evaluated while it may still be training in the background.
evaluate_model() {  # evaluate_model MODEL: gradient ascent on every task, then the random baseline on so
  local model="$1" task
  for task in "${TASKS[@]}"; do
    stage "evaluate $model on $task (3-views)"
    "$G" evaluate --model "$RUNS/grasp/$model" --data "$task" --views 3 \
      --out "$RUNS/eval/$model--$task--gradient-3v" "${EVAL[@]}" "${FORCE_FLAG[@]}"
  done
  stage "baseline: best random candidate by Θ, $model on single-test (3-views)"
  "$G" evaluate --model "$RUNS/grasp/$model" --data single-test --views 3 --method random \
    --out "$RUNS/eval/$model--single-test--random-3v" "${EVAL[@]}" "${FORCE_FLAG[@]}"
}
evaluate_model single-single
evaluate_model single-none

stage "transfer multi-grasp on no-NeRF: the fused Θ (cpu-fused) on set B"
if [[ -n "$fused_pid" ]]; then
  status=0
  wait "$fused_pid" || status=$?
  fused_pid=""
  unset OMP_NUM_THREADS
  cat "$fused_log"
  if [[ $status -ne 0 ]]; then
    echo "the fused transfer failed (exit $status): its log is $fused_log" >&2
    exit "$status"
  fi
else
  "${fused_cmd[@]}"
fi
evaluate_model multi-none

stage "the shipped general model on fresh mo-A scenes (no training)"
"$G" gen-scenes --set A --episodes "$FRESH_EP" --split test --seed 11 --name fresh-multi-A-test --shard-size 50
"$G" evaluate --model general --data fresh-multi-A-test --views 3 "${FRESH_SCENES[@]}" \
  --out "$RUNS/eval-shipped/general--fresh-multi-A-test--gradient-3v" "${EVAL[@]}" "${FORCE_FLAG[@]}"

stage "report"
"$G" report "$RUNS/eval" --format markdown --out "$HOME_DIR/report-trained.md" --figures "$HOME_DIR/figures"
"$G" report "$RUNS/eval-shipped" --format markdown --out "$HOME_DIR/report-shipped.md"
{
  cat "$HOME_DIR/report-trained.md"
  echo
  echo "## The shipped general model (graspnerf models list), not trained here, on fresh mo-A scenes (seed 11)"
  echo
  cat "$HOME_DIR/report-shipped.md"
} > "$HOME_DIR/report.md"
echo
echo "report: $HOME_DIR/report.md, figures: $HOME_DIR/figures ($(( $(date +%s) - start )) s)"
