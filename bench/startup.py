"""Start-up cost of commands that do little: each as a ratio to `python -c "import graspnerf_cli"`, measured
in one run, alternating, the median of --repeats.

    python bench/startup.py [--repeats 5] [--json results/bench/startup/startup.json]

Cases: `--help`, `runs list` on an empty folder, `datasets list`, `models list`, and two stages with nothing to do:
`gen-scenes` that finds its dataset already written, and `pretrain` (smoke) that finds its run finished. The dataset
and the run are made once, before timing, in a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CLI = [sys.executable, "-m", "graspnerf_cli"]


def _seconds(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None, help="write the medians and ratios here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        store, empty = Path(tmp) / "datasets", Path(tmp) / "runs"
        empty.mkdir()
        gen = [*CLI, "gen-scenes", "--set", "B", "--episodes", "1", "--image-size", "64x80", "--out", str(store)]
        subprocess.run(gen, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        dataset = next(p.parent for p in store.rglob("manifest.json"))
        nerf = [
            *CLI,
            "pretrain",
            "--preset",
            "smoke",
            "--data",
            str(dataset),
            "--out",
            str(Path(tmp) / "nerf"),
            "--device",
            "cpu",
        ]
        subprocess.run(nerf, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        cases = {
            "import graspnerf_cli": [sys.executable, "-c", "import graspnerf_cli"],
            "--help": [*CLI, "--help"],
            "runs list (empty folder)": [*CLI, "runs", "list", "--dir", str(empty)],
            "datasets list": [*CLI, "datasets", "list", "--out", str(store)],
            "models list": [*CLI, "models", "list"],
            "gen-scenes, already done": gen,
            "pretrain, already done": nerf,
        }
        times: dict[str, list[float]] = {k: [] for k in cases}
        for _ in range(args.repeats):
            for name, cmd in cases.items():
                times[name].append(_seconds(cmd))
    base = statistics.median(times["import graspnerf_cli"])
    rows = {k: {"median_s": statistics.median(v), "ratio": statistics.median(v) / base} for k, v in times.items()}
    for name, r in rows.items():
        print(f"{name:28s} {r['median_s']:6.2f} s  {r['ratio']:5.2f}x import")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
        doc = {
            "script": "bench/startup.py", "commit": commit, "date": time.strftime("%Y-%m-%d"),
            "cpu": platform.processor() or platform.machine(), "repeats": args.repeats, "cases": rows,
        }  # fmt: skip
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
