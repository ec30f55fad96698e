"""Compress the JSON-lines files of exported runs for committing under results/.

    python pipelines/compress_results.py DIR [--compact] [--trajectories all|first|none]

Every ``*.jsonl`` under DIR (results.jsonl, per-scene.jsonl, metrics.jsonl, attempts.jsonl,
timings.jsonl) becomes ``*.jsonl.gz`` beside it, written reproducibly (no file name, mtime 0: the same
text gives the same bytes), and the plain file is removed; every reader of the package takes either
form (graspnerf_cli/common/jsonl.py). A live run's journal (``*.partial.jsonl``) is left alone.

- ``--compact`` writes each number as the shortest decimal that reads back to the same float32 (the
  precision the model computes in: positions, scores and errors are float32 values), without spaces.
  The manifests, and so every table `graspnerf report` prints, are untouched.
- ``--trajectories first`` keeps the final top five's trajectory (``trajectory``, ``trajectory_scores``)
  of each eval run's first scene only, the scene `report --figures` draws by default; ``none`` drops it
  everywhere. The trajectory figure needs the scene's trajectory; every other figure and `view --eval`
  read the recorded steps, which are all kept.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from graspnerf_cli.common.jsonl import GZ_SUFFIX, gzip_bytes  # noqa: E402

TRAJECTORY_KEYS = ("trajectory", "trajectory_scores")


def _num(v: float) -> str:
    if not math.isfinite(v):
        return json.dumps(v)
    return str(np.float32(v))


def encode(v) -> str:
    """Compact JSON; floats as their shortest float32 decimal."""
    if isinstance(v, bool) or v is None or isinstance(v, (int, str)):
        return json.dumps(v)
    if isinstance(v, float):
        return _num(v)
    if isinstance(v, list):
        return "[" + ",".join(encode(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ",".join(json.dumps(k) + ":" + encode(x) for k, x in v.items()) + "}"
    raise TypeError(f"cannot encode {type(v).__name__}")


def transform(path: Path, text: str, compact: bool, trajectories: str) -> str:
    if not compact and (trajectories == "all" or path.name != "results.jsonl"):
        return text
    out = []
    for i, line in enumerate(x for x in text.splitlines() if x.strip()):
        doc = json.loads(line)
        if path.name == "results.jsonl" and (trajectories == "none" or (trajectories == "first" and i > 0)):
            for k in TRAJECTORY_KEYS:
                doc.pop(k, None)
        out.append(encode(doc) if compact else json.dumps(doc, separators=(",", ":")))
    return "".join(x + "\n" for x in out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--compact", action="store_true", help="numbers as float32's shortest decimal, no spaces")
    ap.add_argument("--trajectories", choices=("all", "first", "none"), default="all")
    args = ap.parse_args()
    if not args.dir.is_dir():
        print(f"compress_results: {args.dir} is not a folder", file=sys.stderr)
        return 2
    n = before = after = 0
    for f in sorted(args.dir.rglob("*.jsonl")):
        if f.name.endswith(".partial.jsonl") or not f.is_file():
            continue
        raw = f.read_bytes()
        text = transform(f, raw.decode("utf-8"), args.compact, args.trajectories)
        gz = gzip_bytes(text.encode("utf-8"))
        f.with_name(f.name + GZ_SUFFIX).write_bytes(gz)
        f.unlink()
        n, before, after = n + 1, before + len(raw), after + len(gz)
    print(f"compressed {n} files under {args.dir}: {before / 1e6:.1f} MB -> {after / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
