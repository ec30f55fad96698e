"""Numbers graspnerf reads are finite and in range: shard values, the gripper config, executed grasps
and loaded weights."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from grasp_fixtures import invoke

from graspnerf_cli.common.atomic import sha256_file
from graspnerf_cli.common.errors import DataCorruptionError
from graspnerf_cli.data import open_dataset, verify_dataset


@pytest.fixture
def copy_store(tmp_path, multi_dataset) -> Path:
    store = tmp_path / "store"
    shutil.copytree(multi_dataset.path, store / "multi-B-train" / "v1")
    return store


def _poison(version: Path, field: str, value: float, scene: int = 1) -> None:
    """Write ``value`` into one element of ``field`` in shard 0 and update the manifest's hashes to match,
    as a crafted or buggy writer would: the bytes check passes, only the values are wrong."""
    shard = version / "shard-00000.h5"
    shard.chmod(0o644)
    with h5py.File(shard, "r+") as h5:
        a = h5[field][scene]
        a.reshape(-1)[0] = value
        h5[field][scene] = a
    path = version / "manifest.json"
    raw = json.loads(path.read_text())
    raw["shards"][0].update(sha256=sha256_file(shard), bytes=shard.stat().st_size)
    raw["totals"]["bytes"] = sum(s["bytes"] for s in raw["shards"])
    path.write_text(json.dumps(raw))


POISONS = [
    ("intrinsics", np.inf),
    ("extrinsics", np.nan),
    ("depth", np.nan),
    ("grasp_x", np.nan),
    ("top_faces", -np.inf),
    ("obj_height", np.nan),
]


@pytest.mark.parametrize(("field", "value"), POISONS)
def test_non_finite_shard_values_are_corrupt_data(copy_store, field, value):
    version = copy_store / "multi-B-train" / "v1"
    _poison(version, field, value)
    report = verify_dataset("multi-B-train", copy_store)
    assert not report.ok
    with pytest.raises(DataCorruptionError, match=f"'{field}' holds NaN or infinite values") as exc:
        report.raise_if_bad()
    assert exc.value.exit_code == 3
    res = invoke("datasets", "verify", "multi-B-train", "--out", copy_store)
    assert res.exit_code == 3 and field in res.output and "Traceback" not in res.output
    with pytest.raises(DataCorruptionError, match=f"{field}.* holds NaN or infinite values") as exc:
        with open_dataset("multi-B-train", copy_store, verify_bytes=True) as ds:
            for _ in ds:
                pass
    assert exc.value.exit_code == 3 and "shard-00000.h5" in str(exc.value)


@pytest.mark.parametrize("field", ["extrinsics", "depth"])
def test_optimize_on_non_finite_cameras_or_depth_exits_3(copy_store, smoke_grasp_model, field):
    version = copy_store / "multi-B-train" / "v1"
    _poison(version, field, np.inf, scene=0)
    res = invoke("optimize", "--model", smoke_grasp_model, "--data", version, "--preset", "smoke", "--scenes", "0")
    assert res.exit_code == 3, res.output
    assert field in res.stderr and "NaN or infinite" in res.stderr and "Traceback" not in res.output


@pytest.mark.parametrize(
    ("field", "value", "what"),
    [("extrinsics", 1e30, "not a rigid motion"), ("intrinsics", -300.0, "focal length that is not positive")],
)
def test_finite_but_impossible_cameras_are_corrupt_data(copy_store, smoke_grasp_model, field, value, what):
    version = copy_store / "multi-B-train" / "v1"
    _poison(version, field, value, scene=0)  # element 0: R[0, 0] of camera 0, or its focal length fx
    report = verify_dataset("multi-B-train", copy_store)
    with pytest.raises(DataCorruptionError, match=what) as exc:
        report.raise_if_bad()
    assert exc.value.exit_code == 3
    res = invoke("optimize", "--model", smoke_grasp_model, "--data", version, "--preset", "smoke", "--scenes", "0")
    assert res.exit_code == 3, res.output
    assert field in res.stderr and what in res.stderr and "Traceback" not in res.output


def test_finite_shards_still_open_and_verify(copy_store):
    assert verify_dataset("multi-B-train", copy_store).ok
    with open_dataset("multi-B-train", copy_store, verify_bytes=True) as ds:
        assert len([s for s in ds]) == 10


@pytest.mark.parametrize(
    "override",
    [
        "cup_radius=Infinity",
        "lift=Infinity",
        "hold_time=Infinity",
        "lift_time=NaN",
        "lift_time=1e9",
        "cup_radius=2.0",
        "suction_force=1e12",
        "min_rise=0.5",  # above the 0.10 m lift: no grasp could succeed
    ],
)
def test_gripper_config_refuses_non_finite_and_unbounded_values(multi_dataset, override):
    res = invoke(
        "execute", "--data", multi_dataset.path, "--scene", 0, "--grasp", 0.5, 0.0, 0.05, "--override", override
    )
    assert res.exit_code == 2, res.output
    assert override.split("=")[0] in res.stderr and len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("grasp", [(170.0, 0.0, 0.05), (0.5, 0.0, -1.0), (0.5, 0.0, 1e6), (0.5, -0.3, 0.05)])
def test_execute_refuses_a_grasp_outside_the_workspace(multi_dataset, grasp):
    res = invoke("execute", "--data", multi_dataset.path, "--scene", 0, "--grasp", *grasp)
    assert res.exit_code == 2, res.output
    assert "outside the workspace" in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_execute_checks_the_dataset_bytes(copy_store):
    version = copy_store / "multi-B-train" / "v1"
    shard = version / "shard-00000.h5"
    shard.chmod(0o644)
    with h5py.File(shard, "r+") as h5:
        pos = h5["obj_position"][0]
        pos[0, 0] -= 0.06  # an object moved, the manifest's hashes left as they were
        h5["obj_position"][0] = pos
    res = invoke("execute", "--data", version, "--scene", 0, "--grasp", 0.5, 0.0, 0.05)
    assert res.exit_code == 3 and "does not match the sha256" in res.stderr, res.output


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_weights_with_non_finite_values_are_refused_on_load(smoke_grasp_model, single_dataset, tmp_path, value):
    import torch
    from safetensors import safe_open
    from safetensors.torch import load_file

    from graspnerf_cli.common.runs import safetensors_bytes

    run = tmp_path / "run"
    shutil.copytree(smoke_grasp_model, run)
    tensors = load_file(str(run / "weights.safetensors"))
    name = next(k for k, t in tensors.items() if t.is_floating_point())
    tensors[name] = tensors[name].clone()
    tensors[name].view(-1)[0] = torch.tensor(value)
    with safe_open(str(run / "weights.safetensors"), "pt") as f:
        metadata = f.metadata()
    (run / "weights.safetensors").write_bytes(safetensors_bytes(tensors, metadata))
    from graspnerf_cli.common.runs import write_hash

    write_hash(run / "weights.safetensors")  # written so by a diverged run: the hash alone cannot tell
    res = invoke("optimize", "--model", run, "--data", single_dataset.path, "--preset", "smoke", "--scenes", "0")
    assert res.exit_code == 3, res.output
    assert "weights.safetensors" in res.stderr and "NaN or infinite" in res.stderr and "Traceback" not in res.output
