"""Rewrite machine paths in exported manifests (JSON and JSONL, plain or .gz, under DIR) as relative ones, in place.

    python pipelines/portable_paths.py results/<topic> --prefix /data/gn/runs/=runs/ --prefix /data/gn/datasets/=datasets/

Every string value that starts with a given prefix gets the replacement instead; a string that is still
an absolute path afterwards is reported, and the exit code is 1, so no machine's path is committed by
mistake. Fingerprints are untouched: no run's identity depends on where it was.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from graspnerf_cli.common.jsonl import gzip_bytes, read_jsonl_text  # noqa: E402


def rewrite(value, prefixes: list[tuple[str, str]], left: list[str]):
    if isinstance(value, dict):
        return {k: rewrite(v, prefixes, left) for k, v in value.items()}
    if isinstance(value, list):
        return [rewrite(v, prefixes, left) for v in value]
    if isinstance(value, str):
        for old, new in prefixes:
            if value.startswith(old):
                return new + value[len(old) :]
        if value.startswith("/") and len(value) > 1 and " " not in value:
            left.append(value)
    return value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--prefix", action="append", default=[], help="OLD=NEW")
    a = ap.parse_args()
    prefixes = [tuple(p.split("=", 1)) for p in a.prefix]
    left: list[str] = []
    n = 0
    files = sorted(a.root.rglob("*.json")) + sorted(a.root.rglob("*.jsonl")) + sorted(a.root.rglob("*.jsonl.gz"))
    for path in files:
        gz = path.name.endswith(".gz")
        text = read_jsonl_text(path) if gz else path.read_text(encoding="utf-8")
        if not any(old in text for old, _ in prefixes) and '"/' not in text:
            continue  # nothing to rewrite or report: the file keeps its bytes
        if path.suffix == ".jsonl" or gz:
            lines = [
                json.dumps(rewrite(json.loads(ln), prefixes, left), separators=(",", ":"))
                for ln in text.splitlines()
                if ln.strip()
            ]
            new = "\n".join(lines) + "\n"
        else:
            new = json.dumps(rewrite(json.loads(text), prefixes, left), indent=2) + "\n"
        if new != text and gz:
            path.write_bytes(gzip_bytes(new.encode("utf-8")))
            n += 1
        elif new != text:
            path.write_text(new, encoding="utf-8")
            n += 1
    print(f"rewrote {n} files under {a.root}")
    for v in sorted(set(left))[:20]:
        print(f"still absolute: {v}")
    raise SystemExit(1 if left else 0)


if __name__ == "__main__":
    main()
