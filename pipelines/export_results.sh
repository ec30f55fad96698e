#!/usr/bin/env bash
# Copy the small outputs of finished runs under SRC into DST (for committing under results/):
# eval runs (manifest.json, results.jsonl, timings.jsonl), declutter runs (attempts.jsonl too), model and backbone runs (manifest.json,
# metrics.jsonl). Never weights, checkpoints or datasets. `graspnerf report DST` reprints the tables.
#
#   bash pipelines/export_results.sh runs results/cpu
set -euo pipefail
src="${1:?usage: export_results.sh SRC DST}"
dst="${2:?usage: export_results.sh SRC DST}"
[[ -d "$src" ]] || { echo "export_results: $src is not a folder" >&2; exit 2; }
n=0
while IFS= read -r -d '' manifest; do
  run="$(dirname "$manifest")"
  rel="${run#"$src"}"; rel="${rel#/}"
  mkdir -p "$dst/$rel"
  for f in manifest.json results.jsonl timings.jsonl metrics.jsonl attempts.jsonl; do
    [[ -f "$run/$f" ]] && cp "$run/$f" "$dst/$rel/$f"
  done
  n=$((n + 1))
done < <(find "$src" -name manifest.json -not -path "*/checkpoints/*" -print0)
echo "exported $n runs from $src to $dst"
