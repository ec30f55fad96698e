"""Data-parallel pretraining: 2 CPU processes under torchrun (gloo) for a few smoke steps."""

import json
import os
import subprocess
import sys

from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.training.backbone_manifest import BackboneManifest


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
    # each process drew its own scene: twice the rays per step of one process
    assert json.loads(proc.stdout[proc.stdout.index("{") :])["status"] == "trained"
