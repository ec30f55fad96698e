"""Reliability: weight files are byte-reproducible."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import load_file

from graspnerf_cli.common.runs import RunDir, safetensors_bytes

ROOT = Path(__file__).resolve().parents[1]


def _tensors() -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {f"layer{i}.weight": torch.randn(3, 5, generator=g) for i in range(12)}


def test_metadata_order_does_not_change_the_bytes(tmp_path):
    meta = {f"key{i}": str(i) for i in range(20)}
    a = safetensors_bytes(_tensors(), meta)
    b = safetensors_bytes(_tensors(), dict(reversed(list(meta.items()))))
    assert a == b
    (n,) = struct.unpack("<Q", a[:8])
    assert n % 8 == 0
    header = json.loads(a[8 : 8 + n])
    assert list(header["__metadata__"]) == sorted(meta)
    run = RunDir(tmp_path / "r")
    run.write_weights(_tensors(), metadata=meta)
    loaded = load_file(str(run.weights_path))
    assert all(torch.equal(loaded[k], v) for k, v in _tensors().items())
    with safe_open(str(run.weights_path), framework="pt") as f:
        assert f.metadata() == meta


def test_same_bytes_in_separate_processes(tmp_path):
    # Hash-map order is seeded per process: compare files written by two interpreters.
    code = (
        "import sys, torch; from graspnerf_cli.common.runs import RunDir;"
        "g = torch.Generator().manual_seed(0);"
        "t = {f'w{i}': torch.randn(2, 2, generator=g) for i in range(8)};"
        "RunDir(sys.argv[1]).write_weights(t, metadata={f'k{i}': 'v' for i in range(16)})"
    )
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}
    for name in ("a", "b"):
        subprocess.run([sys.executable, "-c", code, str(tmp_path / name)], check=True, env=env, timeout=120)
    assert (tmp_path / "a" / "weights.safetensors").read_bytes() == (
        tmp_path / "b" / "weights.safetensors"
    ).read_bytes()
