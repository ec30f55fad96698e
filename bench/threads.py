"""How to spend a CPU's cores: one process on all of them, or one single-thread process per core.

    python bench/threads.py [--preset cpu] [--steps 40] [--threads 2]

Runs `graspnerf pretrain` (on a small dataset it generates in a temporary folder) as separate
processes, one configuration after another, and reads the training rays/s of the last logged steps
from each run's metrics.jsonl:

- 1 thread;
- T threads with OMP_WAIT_POLICY=PASSIVE (what every graspnerf command sets unless you set it);
- T threads with OMP_WAIT_POLICY=ACTIVE (spinning threads; fast on an idle machine only);
- T single-thread processes at once (their rays/s summed).

Prints one JSON document with every configuration's rays/s and its ratio to the single thread,
measured in the same run. Every other job should be paused.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from graspnerf_cli.common.jsonl import read_jsonl_lines

IMAGE_SIZE = {"smoke": "64x80", "cpu": "128x160"}


def _env(threads: int, policy: str, store: Path) -> dict[str, str]:
    return {**os.environ, "OMP_NUM_THREADS": str(threads), "OMP_WAIT_POLICY": policy, "GRASPNERF_DATASETS": str(store)}


def _pretrain(out: Path, preset: str, steps: int, env: dict[str, str]) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "graspnerf_cli", "pretrain", "--data", "single-train", "--preset", preset,
           "--override", f"steps={steps}", "--override", f"eval_every={10 * steps}", "--out", str(out), "--force"]  # fmt: skip
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _rays_per_s(run: Path, proc: subprocess.Popen) -> float:
    _, err = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"pretrain failed ({proc.returncode}):\n{err[-2000:]}")
    rows = [json.loads(line) for line in read_jsonl_lines(run / "metrics.jsonl")]
    rates = [r["rays_per_s"] for r in rows if "rays_per_s" in r]
    tail = rates[len(rates) // 2 :]  # the second half: past the warm-up
    return sum(tail) / len(tail)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="cpu", choices=sorted(IMAGE_SIZE))
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 2, help="T: the cores to spend")
    args = ap.parse_args()
    T = max(2, args.threads)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        store = root / "datasets"
        gen = [sys.executable, "-m", "graspnerf_cli", "gen-scenes", "--set", "single", "--episodes", "12",
               "--image-size", IMAGE_SIZE[args.preset], "--out", str(store)]  # fmt: skip
        subprocess.run(gen, check=True, stdout=subprocess.DEVNULL, env=_env(1, "PASSIVE", store))

        def one(name: str, threads: int, policy: str) -> float:
            run = root / name
            return _rays_per_s(run, _pretrain(run, args.preset, args.steps, _env(threads, policy, store)))

        single = one("t1", 1, "PASSIVE")
        passive = one(f"t{T}-passive", T, "PASSIVE")
        active = one(f"t{T}-active", T, "ACTIVE")
        runs = [root / f"lane{k}" for k in range(T)]
        procs = [_pretrain(r, args.preset, args.steps, _env(1, "PASSIVE", store)) for r in runs]
        lanes = sum(_rays_per_s(r, p) for r, p in zip(runs, procs, strict=True))
    result = {
        "preset": args.preset,
        "steps": args.steps,
        "threads": T,
        "rays_per_s": {
            "1 thread": single,
            f"{T} threads, passive": passive,
            f"{T} threads, active": active,
            f"{T} single-thread processes (sum)": lanes,
        },
        "ratio_to_1_thread": {
            f"{T} threads, passive": passive / single,
            f"{T} threads, active": active / single,
            f"{T} single-thread processes (sum)": lanes / single,
        },
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
