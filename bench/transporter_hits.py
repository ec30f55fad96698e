"""What the translation error cannot tell apart: does the top-1 pick land on the demonstrated object?

For eval runs of any model (NeRF or Transporter) and for a no-learning reference that picks the
highest cell of the fused heightmap, per test task:
- on a top face: share of top-1 picks within 1 mm of some top face (translation error < 1 mm);
- on the demonstrated object: share within 3 mm of the demonstrated (next-removed) object's top faces;
- chance: the mean of 1 / objects in the scene (a pick on a uniformly chosen object).

    python bench/transporter_hits.py EVAL_RUN... [--highest]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from graspnerf_cli.baselines.heightmap import Grid, scene_heightmap
from graspnerf_cli.data import open_dataset
from graspnerf_cli.grasping.evaluation.eval_results import read_results
from graspnerf_cli.grasping.evaluation.metrics import scene_quads, translation_error


def demo_quads(scene) -> np.ndarray:
    j = int(scene.grasp_object)
    return scene.top_faces[j, : int(scene.top_face_count[j])].astype(np.float64)


def score(ds, picks: dict[int, np.ndarray]) -> dict[str, float]:
    on_face, on_demo, chance = [], [], []
    for i, x in picks.items():
        scene = ds[i]
        on_face.append(float(translation_error(x[None], scene_quads(scene))[0]) < 0.001)
        on_demo.append(float(translation_error(x[None], demo_quads(scene))[0]) < 0.003)
        chance.append(1.0 / int(scene.obj_count))
    return {
        "scenes": len(picks),
        "on_top_face": float(np.mean(on_face)),
        "on_demonstrated_object": float(np.mean(on_demo)),
        "chance_demonstrated_object": float(np.mean(chance)),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--highest", action="store_true", help="also the highest-cell reference on each run's scenes")
    args = ap.parse_args()
    out = []
    for run in args.runs:
        m = json.loads((run / "manifest.json").read_text())
        results = read_results(run)
        last = str(m["config"]["record"][-1])
        with open_dataset(m["dataset"]["path"]) as ds:
            picks = {r.scene: np.asarray(r.records[last].positions[0]) for r in results}
            row = {
                "run": str(run),
                "task": m["task_label"],
                "model": f"{m['model']['head']} / {m['model']['backbone']}",
            }
            row.update(score(ds, picks))
            out.append(row)
            if args.highest:
                grid = Grid.over(ds.workspace, 0.4 / 128)
                hp = {}
                for i in picks:
                    hm = scene_heightmap(ds[i], grid)
                    r, c = np.unravel_index(int(np.argmax(hm.height)), hm.height.shape)
                    hp[i] = hm.points()[r, c]
                out.append(
                    {"run": str(run), "task": m["task_label"], "model": "highest heightmap cell", **score(ds, hp)}
                )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
