"""Benchmark: `gen-scenes` throughput against bare pybullet render throughput, measured in one run.

    python bench/gen_scenes.py [--set B] [--episodes 10] [--image-size 128x160] [--workers 1 2] [--shard-size 10]

Prints JSON lines:
  Each measurement runs --repeat times, interleaved; the best (least disturbed) time is kept.
  {"what": "bare_render", ...}    seconds spent in pybullet's camera rendering alone for the same scenes
  {"what": "generate", "workers": K, "ratio_per_worker": ...}
      ratio_per_worker = (generation scenes/s / K) / (bare-render scenes/s of one process); the target
      is >= 0.6 at the default resolution. Generation is the real writer (Simulator, masks, HDF5 shards,
      sha256, manifest), timed end to end including worker start-up; steady_* leave the start-up out
      (shard completions after each worker's first shard; needs more shards than workers).
  {"what": "scaling", ...}        scenes/s with K workers over scenes/s with 1 worker.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--set", default="B", choices=["single", "A", "B", "C"])
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--image-size", default="128x160")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--shard-size", type=int, default=10, help="small, so every worker gets shards")
    p.add_argument("--repeat", type=int, default=3, help="runs of each measurement; the best is kept")
    p.add_argument("--renderer", default="tiny", choices=["tiny", "egl"])
    args = p.parse_args(argv)

    from graspnerf_cli.commands.data import build_config

    cfg = build_config(args.set, args.episodes, "train", 0, "bench", args.shard_size, args.image_size, args.renderer)
    scenes = cfg.total_scenes
    # The load average says whether other processes shared the cores (then scaling cannot show).
    env = {
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
        "set": cfg.set,
        "image_size": list(cfg.sim.image_size),
        "episodes": cfg.episodes,
        "scenes": scenes,
    }

    # Interleave bare render and generation runs, --repeat times, and keep the best (least disturbed)
    # time of each: the load of a shared machine drifts, and interference only ever adds time.
    bare_runs: list[float] = []
    best: dict[int, tuple[float, float | None, int, float]] = {}
    for _ in range(args.repeat):
        bare_runs.append(_bare_render_seconds(cfg))
        for k in args.workers:
            seconds, done, result = _timed_generation(cfg, k)
            # Steady state: shards finished after the first k (one per worker), over the time they took;
            # this leaves out process start-up, which a long run amortises.
            steady = (len(done) - k) * cfg.shard_size / (done[-1] - done[k - 1]) if len(done) > k else None
            if k not in best or seconds < best[k][0]:
                best[k] = (seconds, steady, result.manifest.totals.bytes // scenes, os.getloadavg()[0])
    bare_rate = scenes / min(bare_runs)
    rates = {k: scenes / v[0] for k, v in best.items()}
    print(
        json.dumps(
            {
                "what": "bare_render",
                **env,
                "seconds": [round(b, 4) for b in bare_runs],
                "scenes_per_s": round(bare_rate, 2),
            }
        ),
        flush=True,
    )
    for k, (seconds, steady, bytes_per_scene, load) in best.items():
        row = {
            "what": "generate",
            **env,
            "workers": k,
            "seconds": round(seconds, 3),
            "scenes_per_s": round(scenes / seconds, 2),
            "ratio_per_worker": round(scenes / seconds / k / bare_rate, 3),
            "steady_scenes_per_s": round(steady, 2) if steady else None,
            "steady_ratio_per_worker": round(steady / k / bare_rate, 3) if steady else None,
            "bytes_per_scene": bytes_per_scene,
            "loadavg_1min": round(load, 2),
        }
        print(json.dumps(row), flush=True)
    if 1 in rates:
        speedup = {str(k): round(r / rates[1], 3) for k, r in rates.items()}
        print(json.dumps({"what": "scaling", **env, "speedup": speedup}), flush=True)
    return 0


def _bare_render_seconds(cfg) -> float:
    """pybullet camera-render seconds alone for every scene of the config (one warm-up episode first)."""
    from graspnerf_cli.data import episode_seed
    from graspnerf_cli.sim import Simulator

    with Simulator(cfg.sim) as sim:
        sim.render_bare(episode_seed(cfg.split, cfg.seed, 0), 0)
        return sum(sim.render_bare(episode_seed(cfg.split, cfg.seed, e), e) for e in range(cfg.episodes))


def _timed_generation(cfg, workers: int):
    """Wall seconds of generate_dataset into a fresh store, shard completion times, and the result."""
    from graspnerf_cli.data import generate_dataset

    done: list[float] = []
    with tempfile.TemporaryDirectory(prefix="bench-gen-") as tmp:
        t0 = time.perf_counter()
        result = generate_dataset(
            cfg, Path(tmp), workers=workers, on_shard_written=lambda i: done.append(time.perf_counter())
        )
        seconds = time.perf_counter() - t0
    assert not result.reused and result.manifest.totals.scenes == cfg.total_scenes
    return seconds, done, result


if __name__ == "__main__":
    raise SystemExit(main())
