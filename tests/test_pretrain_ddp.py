"""Data-parallel pretraining: 2 CPU processes under torchrun (gloo) for a few smoke steps. Each rank
records the (scene, source, target) it drew at every step during the run, and the test checks per rank
that it drew its own views: seeded by (seed, step, its rank), different from the other rank's."""

import json
import os
import subprocess
import sys

from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.training.backbone_manifest import BackboneManifest
from graspnerf_cli.training.nerf_data import heldout_split, load_views
from graspnerf_cli.training.pretrain_body import _choose_views

# Runs `graspnerf` with pretrain's view draw wrapped: every call appends {step, rank, draw} to
# <folder>/draws-<RANK>.jsonl. argv: folder, then the graspnerf arguments.
SPY = """
import json, os, sys
from graspnerf_cli.training import pretrain_body as pretrain
real = pretrain._choose_views
log = open(os.path.join(sys.argv[1], "draws-" + os.environ["RANK"] + ".jsonl"), "w")
def spy(views, train_idx, cfg, step, rank):
    out = real(views, train_idx, cfg, step, rank)
    log.write(json.dumps({"step": step, "rank": rank, "draw": list(out[1:])}) + "\\n")
    log.flush()
    return out
pretrain._choose_views = spy
from graspnerf_cli.cli import main
sys.argv = ["graspnerf", *sys.argv[2:]]
main()
"""


def test_torchrun_two_processes(multi_dataset, tmp_path):
    out = tmp_path / "ddp"
    spy = tmp_path / "spy.py"
    spy.write_text(SPY)
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
        str(spy), str(tmp_path), "pretrain", "--data", str(multi_dataset.path), "--preset", "smoke",
        "--steps", "4", "--out", str(out), "--device", "cpu", "--json",
    ]  # fmt: skip
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    manifest = RunDir(out).load_manifest(BackboneManifest)
    assert manifest.world_size == 2 and manifest.metrics.steps == 4
    lines = [r for r in RunDir(out).read_metrics() if "loss" in r]
    assert [r["step"] for r in lines] == [1, 2, 3, 4]  # only rank 0 writes
    assert json.loads(proc.stdout[proc.stdout.index("{") :])["status"] == "trained"
    # Per rank, from the run itself: what each process drew at every step.
    drawn = {}
    for rank in (0, 1):
        recs = [json.loads(line) for line in (tmp_path / f"draws-{rank}.jsonl").read_text().splitlines()]
        assert [r["step"] for r in recs] == [0, 1, 2, 3] and {r["rank"] for r in recs} == {rank}
        drawn[rank] = [tuple(r["draw"]) for r in recs]
    assert drawn[0] != drawn[1]  # data-parallel, not a duplicate run
    # ... and each is the draw seeded by (seed, step, that rank), so a resumed run repeats it.
    cfg = manifest.config
    views = load_views([multi_dataset])
    train_idx, _ = heldout_split(views, cfg.val_scenes)
    for rank in (0, 1):
        assert drawn[rank] == [_choose_views(views, train_idx, cfg, step, rank)[1:] for step in range(4)]
