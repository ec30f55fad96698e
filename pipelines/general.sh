#!/usr/bin/env bash
# The general model: Θ trained on procedurally randomised objects (set R), not on the test sets'
# catalogue, as an average of many seeds; then evaluated on all four test tasks.
#
#   JOBS=2 bash pipelines/general.sh           # the measured recipe (18 members), 2 at a time on 2 cores
#   GRASPNERF_HOME=/data/gn bash pipelines/general.sh   # where everything goes (default ./general-out)
#   COLORS=rgb bash pipelines/general.sh       # only the default colours: nine members (e9)
#   SHORT_SEEDS="0 1" LONG_SEEDS="" bash pipelines/general.sh   # fewer members (cheaper, less accurate)
#   CANDIDATES=4096 bash pipelines/general.sh  # the search's candidate count (default 2048, the cpu preset's)
#   EVAL_SCENES=0,10,20,30,40 bash pipelines/general.sh         # a subset of every test set's 50 scenes
#   METHODS="gradient random" bash pipelines/general.sh         # also the best-random-candidate baseline
#   EVAL_ARGS="--nms-mm 10" bash pipelines/general.sh           # extra flags for every evaluate
#   EVAL_ARGS="--polish-mm 0" bash pipelines/general.sh        # the search without the cpu preset's polish (before the polish)
#   PRESET=smoke TRAIN_EPISODES=2 SHORT_SEEDS=0 LONG_SEEDS= CANDIDATES=256 EVAL_SCENES=0 \
#     bash pipelines/general.sh                # the wiring only, in minutes (no useful model)
#
# Training data: for each colour mode in COLORS (default "rgb rgb-grey"), 60 episodes (300 scenes) of set
# R at seed 2, the set the members were measured on. Members: the `cpu-general` transfer preset (the
# cpu-fused Θ, 10 epochs) at each seed in SHORT_SEEDS (default 0-4) and for 20 epochs at each seed in
# LONG_SEEDS (default 0-3), on every training set; `graspnerf ensemble` averages all of them into
# runs/general. On one fp32 core a 10-epoch member took 8-11 min and a 20-epoch member 15-23 min
# (about 4 core-hours for all 18); evaluation takes 12-13 min per 50 scenes at 2048
# candidates and twice that at 4096. Every stage skips identical finished work and an interrupted
# training continues from its last checkpoint, so the script resumes where it stopped; FORCE=1 redoes
# training and evaluation.
set -euo pipefail
# On a shared CPU, OpenMP threads that spin while waiting make torch up to 10x slower whenever
# another process is busy (measured in docs/EVALUATION.md); passive waiting costs nothing when idle.
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"

HOME_DIR="${GRASPNERF_HOME:-./general-out}"
G="${GRASPNERF:-graspnerf}"
export GRASPNERF_DATASETS="$HOME_DIR/datasets"
RUNS="$HOME_DIR/runs"
PRESET="${PRESET:-cpu-general}"
read -r -a COLOR_MODES <<< "${COLORS:-rgb rgb-grey}"
read -r -a SHORT <<< "${SHORT_SEEDS-0 1 2 3 4}"
read -r -a LONG <<< "${LONG_SEEDS-0 1 2 3}"
read -r -a EVAL_METHODS <<< "${METHODS:-gradient}"
read -r -a EXTRA_EVAL <<< "${EVAL_ARGS:-}"
CANDIDATES="${CANDIDATES:-2048}"
TRAIN_EPISODES="${TRAIN_EPISODES:-60}"
FORCE_FLAG=()
TRAIN_FLAG=(--resume)
if [[ "${FORCE:-0}" == "1" ]]; then FORCE_FLAG=(--force); TRAIN_FLAG=(--force); fi
SCENES_FLAG=()
[[ -n "${EVAL_SCENES:-}" ]] && SCENES_FLAG=(--scenes "$EVAL_SCENES")

usage() { echo "$1" >&2; exit 2; }
(( ${#COLOR_MODES[@]} > 0 )) || usage "COLORS is empty: name one or more of rgb, hsv, rgb-grey"
for c in "${COLOR_MODES[@]}"; do
  [[ "$c" =~ ^(rgb|hsv|rgb-grey)$ ]] || usage "unknown colour mode '$c' in COLORS (use rgb, hsv or rgb-grey)"
done
for s in "${SHORT[@]}" "${LONG[@]}"; do
  [[ "$s" =~ ^[0-9]+$ ]] || usage "seeds must be non-negative integers, got '$s' in SHORT_SEEDS/LONG_SEEDS"
done
members_per_set=$(( ${#SHORT[@]} + ${#LONG[@]} ))
(( members_per_set > 0 )) || usage "SHORT_SEEDS and LONG_SEEDS are both empty: the ensemble needs members"
(( members_per_set * ${#COLOR_MODES[@]} >= 2 )) || usage "one member is not an ensemble: name at least 2 seeds or 2 COLORS"
[[ "$CANDIDATES" =~ ^[1-9][0-9]*$ ]] || usage "CANDIDATES must be a positive integer, got '$CANDIDATES'"
for m in "${EVAL_METHODS[@]}"; do
  [[ "$m" =~ ^(gradient|random|cem)$ ]] || usage "unknown method '$m' in METHODS (use gradient, random or cem)"
done

LOGS="$HOME_DIR/logs"
# shellcheck source=pipelines/lanes.sh
source "$(dirname "${BASH_SOURCE[0]}")/lanes.sh"
gen() { "$G" gen-scenes --shard-size 50 "$@"; }

stage "datasets (train and test seeds never overlap)"
for c in "${COLOR_MODES[@]}"; do
  gen --set R --colors "$c" --episodes "$TRAIN_EPISODES" --split train --seed 2 --name "grasp-R-$c-train"
done
gen --set single --episodes 50 --split test --name single-test
for s in A B C; do gen --set "$s" --episodes 10 --split test --name "multi-$s-test"; done

MEMBERS=()
member() {  # member NAME DATASET [overrides...]
  local name="$1" data="$2"; shift 2
  MEMBERS+=(--model "$RUNS/members/$name")
  stage "train member $name"
  launch "train-$name" "$G" transfer --backbone none --data "$data" --preset "$PRESET" \
    --out "$RUNS/members/$name" "$@" "${TRAIN_FLAG[@]}"
}
for c in "${COLOR_MODES[@]}"; do
  # the long members first: with JOBS > 1 the short ones fill the lanes around them
  for s in "${LONG[@]}"; do
    member "$c-e20-s$s" "grasp-R-$c-train" --override "seed=$s" --override epochs=20 --override eval_every_epochs=20
  done
  for s in "${SHORT[@]}"; do member "$c-s$s" "grasp-R-$c-train" --override "seed=$s"; done
done
drain

stage "ensemble of $(( ${#MEMBERS[@]} / 2 )) members"
"$G" ensemble "${MEMBERS[@]}" --out "$RUNS/general" "${FORCE_FLAG[@]}"

for method in "${EVAL_METHODS[@]}"; do
  for task in single-test multi-A-test multi-B-test multi-C-test; do
    stage "evaluate the general model on $task ($method, 3-views, $CANDIDATES candidates)"
    launch "eval-$task-$method" "$G" evaluate --model "$RUNS/general" --data "$task" --views 3 --preset cpu \
      --method "$method" --candidates "$CANDIDATES" --out "$RUNS/eval/general--$task--$method-3v" \
      "${SCENES_FLAG[@]}" "${EXTRA_EVAL[@]}" "${FORCE_FLAG[@]}"
  done
done
drain

stage "report"
"$G" report "$RUNS/eval" --format markdown --out "$HOME_DIR/report.md"
echo "report: $HOME_DIR/report.md; total $(( $(date +%s) - lanes_start )) s"
