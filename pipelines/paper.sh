#!/usr/bin/env bash
# The paper's whole experiment matrix (sections 4-5) and Table 1.
#
#   bash pipelines/paper.sh                       # PRESET=paper: meant for a GPU
#   TORCHRUN="torchrun --nproc-per-node 4" bash pipelines/paper.sh   # data-parallel pretraining
#   PRESET=cpu bash pipelines/paper.sh            # the same matrix at the cpu preset, on a CPU
#   GRASPNERF_HOME=/data/gn bash pipelines/paper.sh                  # where everything goes
#   EVAL_SCENES=0,5,10,15,20,25,30,35,40,45 PRESET=cpu bash pipelines/paper.sh  # 10 of each task's 50 scenes
#   EVAL_ARGS="--halving 2,4,6,8" PRESET=cpu bash pipelines/paper.sh    # extra flags for every evaluate
#   JOBS=2 PRESET=cpu bash pipelines/paper.sh     # independent stages 2 at a time, 1 thread each on 2 cores
#
# Training data at the paper's sizes: single-NeRF 100 single episodes; multi-NeRF 100 episodes of set
# A (500 scenes); single-grasp 100 single scenes; multi-grasp 20 episodes of set B (100 scenes).
# 3 backbones (no-, single-, multi-NeRF) x 2 heads (single-, multi-grasp) = 6 models; each evaluated on
# 4 test tasks (so: 50 single episodes; mo-A/B/C: 10 episodes = 50 scenes each) x 2 objectives
# (1-view, 3-views), recording steps 8, 12, 16; plus the random and CEM baselines for the
# multi-NeRF/multi-grasp model. Every stage skips identical finished work, so the script resumes
# where it stopped (an interrupted training from its last checkpoint); FORCE=1 redoes training and evaluation. ONLY="multi-multi" restricts the models.
set -euo pipefail
# On a shared CPU, OpenMP threads that spin while waiting make torch up to 10x slower whenever
# another process is busy (measured in docs/EVALUATION.md); passive waiting costs nothing when idle.
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"

PRESET="${PRESET:-paper}"
HOME_DIR="${GRASPNERF_HOME:-./paper-out}"
G="${GRASPNERF:-graspnerf}"
export GRASPNERF_DATASETS="$HOME_DIR/datasets"
RUNS="$HOME_DIR/runs"
FORCE_FLAG=()
[[ "${FORCE:-0}" == "1" ]] && FORCE_FLAG=(--force)
# Trainings continue from their last checkpoint when the script was stopped mid-stage.
TRAIN_FLAG=(--resume)
[[ "${FORCE:-0}" == "1" ]] && TRAIN_FLAG=(--force)
# A subset of every test set's scenes (comma list of indices), for a matrix that must fit in hours on a CPU.
SCENES_FLAG=()
[[ -n "${EVAL_SCENES:-}" ]] && SCENES_FLAG=(--scenes "$EVAL_SCENES")
read -r -a EXTRA_EVAL <<< "${EVAL_ARGS:-}"
case "$PRESET" in
  paper|cpu) ;;
  *) echo "unknown PRESET=$PRESET (use paper or cpu)" >&2; exit 2 ;;
esac
# Pretraining is the long stage: run it under torchrun when asked (DDP); everything else is one process.
if [[ -n "${TORCHRUN:-}" ]]; then
  read -r -a PRETRAIN_CMD <<< "$TORCHRUN -m graspnerf_cli pretrain"
else
  PRETRAIN_CMD=("$G" pretrain)
fi
# JOBS=N runs the independent stages of each group (the pretrains beside the no-NeRF transfers, the
# frozen transfers, the evaluations) N at a time (pipelines/lanes.sh).
LOGS="$HOME_DIR/logs"
# shellcheck source=pipelines/lanes.sh
source "$(dirname "${BASH_SOURCE[0]}")/lanes.sh"
gen() { "$G" gen-scenes --shard-size 50 "$@"; }

stage "datasets (train and test seeds never overlap)"
gen --set single --episodes 100 --split train --seed 0 --name nerf-single-train
gen --set A --episodes 100 --split train --seed 0 --name nerf-multi-A-train
gen --set single --episodes 100 --split train --seed 1 --name grasp-single-train
gen --set B --episodes 20 --split train --seed 1 --name grasp-multi-B-train
gen --set single --episodes 50 --split test --name single-test
for s in A B C; do gen --set "$s" --episodes 10 --split test --name "multi-$s-test"; done

declare -A HEAD_DATA=([single]=grasp-single-train [multi]=grasp-multi-B-train)
MODELS=()
for head in single multi; do
  for bb in none single multi; do
    name="$head-$bb"
    if [[ -n "${ONLY:-}" && " $ONLY " != *" $name "* ]]; then continue; fi
    MODELS+=("$name")
  done
done
transfer() {  # transfer MODEL: head-backbone
  local head="${1%-*}" bb="${1#*-}" backbone="none"
  if [[ "$bb" != none ]]; then backbone="$RUNS/nerf/$bb"; fi
  stage "transfer $head-grasp on $bb backbone"
  launch "transfer-$1" "$G" transfer --backbone "$backbone" --data "${HEAD_DATA[$head]}" --preset "$PRESET" \
    --out "$RUNS/grasp/$1" "${TRAIN_FLAG[@]}"
}

stage "pretrain single-NeRF and multi-NeRF ($PRESET)"
launch pretrain-single "${PRETRAIN_CMD[@]}" --data nerf-single-train --preset "$PRESET" --out "$RUNS/nerf/single" "${TRAIN_FLAG[@]}"
launch pretrain-multi "${PRETRAIN_CMD[@]}" --data nerf-multi-A-train --preset "$PRESET" --out "$RUNS/nerf/multi" "${TRAIN_FLAG[@]}"
# The no-NeRF models need no backbone: they train beside the pretrains.
for model in "${MODELS[@]}"; do
  if [[ "$model" == *-none ]]; then transfer "$model"; fi
done
drain
for model in "${MODELS[@]}"; do
  if [[ "$model" != *-none ]]; then transfer "$model"; fi
done
drain

for model in "${MODELS[@]}"; do
  for task in single-test multi-A-test multi-B-test multi-C-test; do
    for views in 1 3; do
      stage "evaluate $model on $task ($views-view)"
      launch "eval-$model--$task--${views}v" "$G" evaluate --model "$RUNS/grasp/$model" --data "$task" --views "$views" --preset "$PRESET" \
        --out "$RUNS/eval/$model--$task--gradient-${views}v" "${SCENES_FLAG[@]}" "${EXTRA_EVAL[@]}" "${FORCE_FLAG[@]}"
    done
  done
done
base="multi-multi"
[[ " ${MODELS[*]} " == *" $base "* ]] || base="${MODELS[0]}"
for method in random cem; do
  for task in single-test multi-A-test multi-B-test multi-C-test; do
    stage "baseline $method with $base on $task (3-views)"
    launch "eval-$base--$task--$method" "$G" evaluate --model "$RUNS/grasp/$base" --data "$task" --views 3 --method "$method" --preset "$PRESET" \
      --out "$RUNS/eval/$base--$task--$method-3v" "${SCENES_FLAG[@]}" "${FORCE_FLAG[@]}"
  done
done

drain

stage "report"
"$G" report "$RUNS/eval" --format markdown --out "$HOME_DIR/report.md" --figures "$HOME_DIR/figures"
"$G" report "$RUNS/eval" --format csv --out "$HOME_DIR/report.csv" >/dev/null
echo "report: $HOME_DIR/report.md, figures: $HOME_DIR/figures; total $(( $(date +%s) - lanes_start )) s"
