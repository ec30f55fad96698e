#!/usr/bin/env bash
# Copy the small outputs of finished runs under SRC into DST (for committing under results/):
# eval runs (manifest.json, results.jsonl, timings.jsonl), declutter runs (attempts.jsonl too), model and backbone runs (manifest.json,
# metrics.jsonl). Never weights, checkpoints or datasets. Every .jsonl is then written compressed, as
# .jsonl.gz (pipelines/compress_results.py: reproducible bytes, numbers as float32's shortest decimal, the
# final trajectory kept for each eval run's first scene), which every reader takes as it takes the plain
# file. `graspnerf report DST` reprints the tables.
#
#   bash pipelines/export_results.sh runs results/general-model/e18/test
#   TRIM=1 bash pipelines/export_results.sh runs results/<topic>   # per-scene.jsonl instead of results.jsonl:
#       each scene's last recorded step only (positions, scores, errors, seals), no trajectories or faces
#       (about 4 % of the bytes; values rounded to 0.01 mm); the manifests keep every table's numbers.
#   GZIP=0 ...   # keep the plain .jsonl files
set -euo pipefail
src="${1:?usage: export_results.sh SRC DST}"
dst="${2:?usage: export_results.sh SRC DST}"
src="${src%/}"
[[ -d "$src" ]] || { echo "export_results: $src is not a folder" >&2; exit 2; }
n=0
while IFS= read -r -d '' manifest; do
  run="$(dirname "$manifest")"
  rel="${run#"$src"}"; rel="${rel#/}"
  mkdir -p "$dst/$rel"
  files=(manifest.json timings.jsonl metrics.jsonl attempts.jsonl)
  [[ "${TRIM:-0}" == "1" ]] || files+=(results.jsonl)
  for f in "${files[@]}"; do
    [[ -f "$run/$f" ]] && cp "$run/$f" "$dst/$rel/$f"
  done
  if [[ "${TRIM:-0}" == "1" && -f "$run/results.jsonl" ]]; then
    python3 - "$run/results.jsonl" "$dst/$rel/per-scene.jsonl" <<'PY'
import json, sys
keep = ("scene", "episode", "step", "objects", "random_candidate_mm", "evaluations")
with open(sys.argv[1]) as src, open(sys.argv[2], "w") as out:
    for line in src:
        d = json.loads(line)
        last = max(d["records"], key=int)
        r = d["records"][last]
        rnd = lambda v, n: [rnd(x, n) for x in v] if isinstance(v, list) else (round(v, n) if isinstance(v, float) else v)
        # 0.01 mm positions, 0.001 mm errors: finer than anything a table prints
        rec = {"step": int(last), **{k: rnd(v, 5 if k == "positions" else 4 if k == "scores" else 3) for k, v in r.items()}}
        out.write(json.dumps({**{k: d[k] for k in keep if k in d}, "last_record": rec}, separators=(",", ":")) + "\n")
PY
  fi
  n=$((n + 1))
done < <(find "$src" -name manifest.json -not -path "*/checkpoints/*" -print0)
if [[ "${GZIP:-1}" == "1" && -d "$dst" ]]; then
  python3 "$(dirname "$0")/compress_results.py" "$dst" --compact --trajectories first
fi
echo "exported $n runs from $src to $dst"
