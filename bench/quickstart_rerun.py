"""The second quickstart run (every stage finds its work done) of this checkout against another one, as a ratio
measured in one run, alternating, the median of --repeats.

    git worktree add --detach /tmp/qs-base <commit>
    python bench/quickstart_rerun.py --baseline /tmp/qs-base [--preset smoke] [--repeats 3] \
        [--json results/bench/quickstart-rerun/quickstart-rerun.json]

Each checkout gets its own GRASPNERF_HOME under --work (made by a first run there when missing; that run is not
timed), and runs `pipelines/quickstart.sh` with its own package first on PYTHONPATH and one thread per process.
A second run that trains or evaluates anything is refused: it would not be the case measured.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def _run(checkout: Path, home: Path, preset: str) -> tuple[float, str]:
    env = {
        **os.environ, "PYTHONPATH": str(checkout), "GRASPNERF_HOME": str(home), "PRESET": preset,
        "OMP_NUM_THREADS": "1", "PARALLEL": "0",
    }  # fmt: skip
    t0 = time.perf_counter()
    done = subprocess.run(
        ["bash", "pipelines/quickstart.sh"], cwd=checkout, env=env, capture_output=True, text=True, check=False
    )
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"quickstart in {checkout} failed (exit {done.returncode}):\n{done.stderr[-2000:]}")
    return seconds, done.stdout + done.stderr


def _manifests(home: Path) -> dict[str, int]:
    """Every dataset and run manifest under ``home`` with its mtime: a stage that redoes its work rewrites one."""
    return {str(p): p.stat().st_mtime_ns for p in sorted(home.rglob("manifest.json"))}


def _cpu() -> str:
    """The CPU's model name and its bf16 flags (Linux), for the result's provenance."""
    from graspnerf_cli.common.precision import BF16_CPU_FLAGS, cpu_flags

    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or platform.machine()
    name = next((ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("model name")), "?")
    bf16 = [f for f in BF16_CPU_FLAGS if f in cpu_flags()]
    return f"{name} ({', '.join(bf16) or 'no bf16'}), {os.cpu_count()} cores"


def _commit(checkout: Path) -> str:
    return subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=checkout, capture_output=True, text=True, check=False
    ).stdout.strip()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", type=Path, required=True, help="a checkout of the commit to compare with")
    ap.add_argument("--preset", default="smoke", choices=["smoke", "quick"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", type=Path, default=Path("quickstart-rerun-out"), help="the two GRASPNERF_HOMEs")
    ap.add_argument("--json", type=Path, default=None, help="write the medians and the ratio here")
    args = ap.parse_args()
    checkouts = {"baseline": args.baseline.resolve(), "this": HERE}
    homes = {name: (args.work / name).resolve() for name in checkouts}
    for name, checkout in checkouts.items():
        if not (homes[name] / "report.md").is_file():
            print(f"first run of {name} ({checkout}) into {homes[name]} (not timed)", flush=True)
            _run(checkout, homes[name], args.preset)
    times: dict[str, list[float]] = {name: [] for name in checkouts}
    for _ in range(args.repeats):
        for name, checkout in checkouts.items():
            before = _manifests(homes[name])
            seconds, _ = _run(checkout, homes[name], args.preset)
            if _manifests(homes[name]) != before:
                raise SystemExit(f"the second run of {name} redid a stage; remove {homes[name]} and run again")
            times[name].append(seconds)
            print(f"{name:8s} {seconds:6.1f} s", flush=True)
    medians = {name: statistics.median(v) for name, v in times.items()}
    ratio = medians["this"] / medians["baseline"]
    print(f"second quickstart run, {args.preset}: this {medians['this']:.1f} s, baseline {medians['baseline']:.1f} s, "
          f"ratio {ratio:.3f}")  # fmt: skip
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {
            "script": "bench/quickstart_rerun.py", "commit": _commit(HERE), "baseline_commit": _commit(checkouts["baseline"]),
            "date": time.strftime("%Y-%m-%d"), "cpu": _cpu(),
            "preset": args.preset, "repeats": args.repeats, "seconds": times, "median_s": medians, "ratio": ratio,
        }  # fmt: skip
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
