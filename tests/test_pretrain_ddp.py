"""Data-parallel pretraining: 2 CPU processes under torchrun (gloo) for a few smoke steps; the ranks
draw different views."""

import json
import os
import subprocess
import sys

from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.training.backbone_manifest import BackboneManifest
from graspnerf_cli.training.nerf_data import heldout_split, load_views
from graspnerf_cli.training.pretrain import _choose_views


def test_torchrun_two_processes(multi_dataset, tmp_path):
    out = tmp_path / "ddp"
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
        "-m", "graspnerf_cli", "pretrain", "--data", str(multi_dataset.path), "--preset", "smoke",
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
    # Per rank: each process draws its own (scene, source, target) at every step, seeded by (seed,
    # step, rank), so the two ranks train on different views (data-parallel, not a duplicate run).
    cfg = manifest.config
    views = load_views([multi_dataset])
    train_idx, _ = heldout_split(views, cfg.val_scenes)
    draws = {rank: [_choose_views(views, train_idx, cfg, step, rank)[1:] for step in range(4)] for rank in (0, 1)}
    assert draws[0] != draws[1]
