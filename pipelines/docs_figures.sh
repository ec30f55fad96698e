#!/usr/bin/env bash
# Regenerate the PNGs in docs/img that show what the code draws, from the current code, at a small size
# that runs on 2 CPU cores in a few minutes: small test datasets in a temporary store, the shipped model
# (`--model general`) where a grasp model is needed, and the committed label-efficiency manifests for
# that plot. Their numbers are not results (docs/RESULTS.md states those, with the command and commit
# of each).
#
# Three PNGs are pictures of measured models that are not shipped and are left alone:
# render-multi-A-test-0.png and nerf-fused-render.png (NeRFs trained for 19 and 20 minutes; a smoke
# pretrain renders a blur) and section-multi-C-test-17-em5.png (a grasp-model ensemble's failure).
#
#   pipelines/docs_figures.sh                       # writes docs/img/*.png
#   OUT=/tmp/img EPISODES=2 pipelines/docs_figures.sh
#
# Knobs (environment):
#   OUT            folder the PNGs go to (default docs/img; must exist)
#   WORK           scratch folder for datasets and runs (default: a new temporary folder, removed at the end)
#   EPISODES       test episodes per dataset, 1..10 (default 2: 10 scenes each)
#   LABEL_RESULTS  the label-efficiency manifests (default results/nerf-pretraining)
#   DEVICE         cpu, cuda or auto (default cpu)
set -euo pipefail
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
OUT="${OUT:-docs/img}"
EPISODES="${EPISODES:-2}"
LABEL_RESULTS="${LABEL_RESULTS:-results/nerf-pretraining}"
DEVICE="${DEVICE:-cpu}"

die() { echo "docs_figures.sh: $*" >&2; exit 2; }
int_in() {  # NAME VALUE LOW HIGH
  [[ "$2" =~ ^[0-9]+$ ]] && (( $2 >= $3 && $2 <= $4 )) || die "$1=$2 must be an integer in $3..$4"
}
int_in EPISODES "$EPISODES" 1 10
[[ "$DEVICE" =~ ^(cpu|cuda|auto)$ ]] || die "DEVICE=$DEVICE must be cpu, cuda or auto"
[[ -d "$OUT" && -w "$OUT" ]] || die "OUT=$OUT is not a writable folder (create it first)"
[[ -d "$LABEL_RESULTS" ]] || die "LABEL_RESULTS=$LABEL_RESULTS is not a folder (the label-efficiency manifests)"

G=(python -m graspnerf_cli)
if [[ -z "${WORK:-}" ]]; then
  WORK="$(mktemp -d)"
  trap 'rm -rf "$WORK"' EXIT
fi
mkdir -p "$WORK"
export GRASPNERF_DATASETS="$WORK/datasets" GRASPNERF_RUNS="$WORK/runs"
FIG="$WORK/figures"
mkdir -p "$FIG"
start=$(date +%s)
stage() { echo "== $* ($(( $(date +%s) - start )) s)" >&2; }

stage "datasets: $EPISODES test episode(s) of sets A and B"
for s in A B; do
  "${G[@]}" gen-scenes --set "$s" --episodes "$EPISODES" --split test --name "multi-$s-test" >/dev/null
done

stage "Θ of the shipped model: heat map (Fig. 3)"
"${G[@]}" heatmap --model general --data multi-B-test --scene 0 --png "$OUT/heatmap-multi-B-test-0.png" \
  --device "$DEVICE" >/dev/null

stage "evaluate the shipped model (smoke preset) on mo-A and mo-B: error and trajectory figures"
for s in A B; do
  "${G[@]}" evaluate --model general --data "multi-$s-test" --views 3 --preset smoke --device "$DEVICE" \
    --out "$WORK/runs/eval/general--multi-$s-test" >/dev/null
done
"${G[@]}" report "$WORK/runs/eval/general--multi-B-test" --figures "$FIG/b" >/dev/null
cp "$FIG/b/errors-mo-B-gradient.png" "$OUT/errors-mo-B-gradient.png"
"${G[@]}" report "$WORK/runs/eval/general--multi-A-test" --figures "$FIG/a" --scene 0 >/dev/null
cp "$FIG"/a/trajectories-mo-A-*-scene0.png "$OUT/trajectories-mo-A-scene0.png"

stage "the 3-D view's matplotlib drawing of the mo-B evaluation"
"${G[@]}" view --eval "$WORK/runs/eval/general--multi-B-test" --scene 0 --png "$OUT/view-multi-B-test-0.png" \
  --device "$DEVICE" >/dev/null

stage "one clutter-removal episode of the shipped model on set C (episode strip)"
"${G[@]}" declutter --model general --set C --episodes 1 --method gradient --preset smoke --device "$DEVICE" \
  --out "$WORK/runs/declutter/C--gradient" >/dev/null
"${G[@]}" report "$WORK/runs/declutter/C--gradient" --figures "$FIG/d" >/dev/null
cp "$FIG/d/declutter-episode-C--gradient-episode0.png" "$OUT/declutter-episode-C--gradient-episode0.png"

stage "the label-efficiency plot from $LABEL_RESULTS"
python pipelines/label_efficiency.py "$LABEL_RESULTS" --png "$OUT/label-efficiency.png" >/dev/null

stage "done: $(ls "$OUT"/*.png | wc -l) PNGs in $OUT"
