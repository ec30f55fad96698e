"""What the shipped general model costs against an 18-member ensemble of its architecture, in one process.

The general model that meets every accuracy target is the mean of 18 networks of the shipped model's
architecture (docs/RESULTS.md); its search costs 18 networks' Θ per candidate whatever their weights. This
times `optimize` on the example observation (examples/scene0, the cpu preset: 2048 candidates, halving,
polish) with the shipped model, and with an ensemble of 18 copies of it, alternating repeats, and prints
the ratio of the medians, with the absolute seconds of this machine. Prints one JSON document.

    OMP_NUM_THREADS=1 python bench/shipped_model.py [--repeats 3] [--members 18]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch

from graspnerf_cli.grasping.search.observation import load_observation
from graspnerf_cli.grasping.search.predict import optimize_observation
from graspnerf_cli.inference.load import load_grasp_model
from graspnerf_cli.model.ensemble import GraspEnsemble
from graspnerf_cli.models import resolve_model
from graspnerf_cli.presets import resolve

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scene0"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--members", type=int, default=18)
    a = ap.parse_args()
    model, _ = load_grasp_model(resolve_model("general"))
    ensemble = GraspEnsemble([model] * a.members).eval()
    obs = load_observation([EXAMPLE], image_size=tuple(model.nerf.cfg.image_size))
    cfg = resolve("optimize", "cpu")
    times: dict[str, list[float]] = {"shipped": [], "ensemble": []}
    for _ in range(a.repeats):
        for name, m in (("shipped", model), ("ensemble", ensemble)):
            t0 = time.perf_counter()
            optimize_observation(m, obs.rgb, obs.intrinsics, obs.extrinsics, obs.workspace, cfg, seed=0)
            times[name].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(
        json.dumps(
            {
                "threads": torch.get_num_threads(),
                "seconds_per_scene": med,
                "runs": times,
                "members": a.members,
                "shipped_over_ensemble": med["shipped"] / med["ensemble"],
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
