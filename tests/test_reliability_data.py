"""Reliability: names and shards confined, bytes checked on open."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import h5py
import pytest
from grasp_fixtures import invoke

from graspnerf_cli.common.atomic import fingerprint
from graspnerf_cli.common.errors import DataCorruptionError, ValidationError
from graspnerf_cli.data import open_dataset, verify_dataset
from graspnerf_cli.data.integrity import CACHE_NAME, verify_shard_bytes
from graspnerf_cli.data.layout import IMAGE_COMPRESSION, IMAGE_COMPRESSION_LEVEL, SCHEMA_VERSION
from graspnerf_cli.data.manifest import load_manifest
from graspnerf_cli.data.store import resolve_ref


@pytest.fixture
def copy_store(tmp_path, multi_dataset) -> Path:
    store = tmp_path / "store"
    shutil.copytree(multi_dataset.path, store / "multi-B-train" / "v1")
    return store


def _version(store: Path) -> Path:
    return store / "multi-B-train" / "v1"


def _edit_manifest(folder: Path, edit) -> None:
    path = folder / "manifest.json"
    raw = json.loads(path.read_text())
    edit(raw)
    path.write_text(json.dumps(raw))


def _recomputed_fingerprint(raw: dict) -> str:
    """What an attacker computes so that the edited config still matches its fingerprint."""
    from graspnerf_cli.sim import SIM_VERSION

    return fingerprint(
        {
            "schema_version": SCHEMA_VERSION,
            "sim_version": SIM_VERSION,
            "compression": [IMAGE_COMPRESSION, IMAGE_COMPRESSION_LEVEL],
            "config": raw["config"],
            "catalog": raw["catalog"],
        }
    )


@pytest.mark.parametrize("name", ["../../../../elsewhere/pwn", "/abs/elsewhere/pwn", "a/b", ".hidden", "x\\y"])
def test_crafted_dataset_name_is_rejected_wherever_a_manifest_is_read(copy_store, tmp_path, monkeypatch, name):
    def edit(raw):
        raw["name"] = raw["config"]["name"] = name
        raw["config_fingerprint"] = _recomputed_fingerprint(raw)

    _edit_manifest(_version(copy_store), edit)
    with pytest.raises(ValidationError, match="field name"):
        load_manifest(_version(copy_store) / "manifest.json")
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    res = invoke("transfer", "--backbone", "none", "--data", _version(copy_store), "--preset", "smoke")
    assert res.exit_code == 2, res.output
    assert "field name" in res.stderr and "Traceback" not in res.output
    assert not (work / "runs").exists()
    assert not any("pwn" in str(p) for p in tmp_path.rglob("*"))
    assert invoke("datasets", "show", _version(copy_store)).exit_code == 2


@pytest.mark.parametrize("file", ["/etc/passwd", "../../outside.h5", "sub/shard-00000.h5", "shard-0.h5"])
def test_shard_names_must_be_bare_shard_files(copy_store, file):
    _edit_manifest(_version(copy_store), lambda raw: raw["shards"][0].update(file=file))
    for args in (("datasets", "verify"), ("datasets", "show")):
        res = invoke(*args, "multi-B-train", "--out", copy_store)
        assert res.exit_code == 2, res.output
        assert "shards.0.file" in res.stderr and "all OK" not in res.output
    if file == "/etc/passwd":
        st = os.stat(file)
        assert str(st.st_size) not in res.stderr  # nothing about the outside file is printed


def test_symlinked_shard_leaving_the_version_folder_is_refused(copy_store, tmp_path):
    shard = _version(copy_store) / "shard-00001.h5"
    outside = tmp_path / "outside.h5"
    shutil.move(shard, outside)  # same bytes, same sha256: only the location is wrong
    shard.symlink_to(outside)
    res = invoke("datasets", "verify", "multi-B-train", "--out", copy_store)
    assert res.exit_code == 3 and "leads out of its version folder" in res.stderr
    assert "all OK" not in res.output
    with pytest.raises(DataCorruptionError, match="leads out"):
        open_dataset("multi-B-train", copy_store)
    # a link that stays inside the folder is fine
    shard.unlink()
    shutil.move(outside, _version(copy_store) / "real.h5")
    shard.symlink_to("real.h5")
    assert verify_dataset("multi-B-train", copy_store).ok


def test_shard_with_an_external_link_is_corrupt(copy_store, tmp_path):
    shard = _version(copy_store) / "shard-00000.h5"
    other = tmp_path / "other.h5"
    shutil.copy(shard, other)
    os.chmod(shard, 0o644)
    with h5py.File(shard, "r+") as h5:
        del h5["grasp_x"]
        h5["grasp_x"] = h5py.ExternalLink(str(other), "grasp_x")
    report = verify_dataset("multi-B-train", copy_store)
    assert any("link" in p for s in report.shards for p in s.problems)


def _flip_grasp_x_byte(shard: Path) -> None:
    with h5py.File(shard, "r") as h5:
        offset = h5["grasp_x"].id.get_offset()  # contiguous, uncompressed: a silent wrong value
    os.chmod(shard, 0o644)
    with open(shard, "r+b") as f:
        f.seek(offset + 11)  # scene 0, z (float32 index 2), most significant byte
        b = f.read(1)
        f.seek(offset + 11)
        f.write(bytes([b[0] ^ 0x01]))


def test_flipped_byte_fails_every_training_and_evaluation_open(copy_store, multi_dataset, tmp_path):
    _flip_grasp_x_byte(_version(copy_store) / "shard-00000.h5")
    with open_dataset("multi-B-train", copy_store) as ds:  # a plain open (show) reads the changed value
        assert ds[0].grasp_x[2] != multi_dataset[0].grasp_x[2]
    with pytest.raises(DataCorruptionError, match="shard-00000.h5 does not match the sha256") as exc:
        open_dataset("multi-B-train", copy_store, verify_bytes=True)
    assert exc.value.exit_code == 3
    data = _version(copy_store)
    res = invoke("pretrain", "--preset", "smoke", "--data", data, "--out", tmp_path / "bb")
    assert res.exit_code == 3 and "shard-00000.h5" in res.stderr, res.output
    res = invoke("transfer", "--backbone", "none", "--data", data, "--preset", "smoke", "--out", tmp_path / "g")
    assert res.exit_code == 3 and "shard-00000.h5" in res.stderr, res.output
    assert not (tmp_path / "bb").exists() and not (tmp_path / "g").exists()


def test_flipped_byte_fails_evaluate_and_optimize(copy_store, smoke_grasp_model, tmp_path):
    _flip_grasp_x_byte(_version(copy_store) / "shard-00001.h5")
    data = _version(copy_store)
    res = invoke("evaluate", "--model", smoke_grasp_model, "--data", data, "--preset", "smoke", "--out", tmp_path / "e")
    assert res.exit_code == 3 and "shard-00001.h5" in res.stderr, res.output
    res = invoke("optimize", "--model", smoke_grasp_model, "--data", data, "--preset", "smoke", "--scenes", "0")
    assert res.exit_code == 3 and "shard-00001.h5" in res.stderr, res.output
    assert not (tmp_path / "e").exists()


def test_hash_is_cached_per_shard_and_redone_when_the_file_changes(copy_store):
    ref = resolve_ref("multi-B-train", copy_store)
    man = load_manifest(ref.path / "manifest.json")
    assert verify_shard_bytes(ref, man) == 3
    cache = copy_store / CACHE_NAME
    entries = json.loads(cache.read_text())["shards"]
    assert sorted(Path(k).name for k in entries) == ["shard-00000.h5", "shard-00001.h5", "shard-00002.h5"]
    assert {"size", "mtime_ns", "ctime_ns", "inode", "sha256"} <= set(next(iter(entries.values())))
    assert verify_shard_bytes(ref, man) == 0
    shard = ref.path / "shard-00002.h5"
    st = shard.stat()
    _flip_grasp_x_byte(shard)
    os.utime(shard, ns=(st.st_atime_ns, st.st_mtime_ns))  # mtime put back: ctime still changed
    with pytest.raises(DataCorruptionError, match="shard-00002.h5"):
        verify_shard_bytes(ref, man)


def test_read_only_store_still_verifies(copy_store):
    ref = resolve_ref("multi-B-train", copy_store)
    man = load_manifest(ref.path / "manifest.json")
    os.chmod(copy_store, 0o555)
    try:
        if os.access(copy_store, os.W_OK):
            pytest.skip("running as a user who can write anywhere")
        assert verify_shard_bytes(ref, man) == 3
        assert verify_shard_bytes(ref, man) == 3  # not remembered, still checked
    finally:
        os.chmod(copy_store, 0o755)


def test_schema_version_as_a_string_says_so(copy_store):
    _edit_manifest(_version(copy_store), lambda raw: raw.update(schema_version="1"))
    with pytest.raises(ValidationError, match='schema_version must be an integer, got "1"'):
        load_manifest(_version(copy_store) / "manifest.json")


def test_show_rejects_a_negative_scene(copy_store):
    res = invoke("datasets", "show", "multi-B-train", "--out", copy_store, "--scene", "-1")
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_lineage_paths_are_absolute_whatever_the_cwd(copy_store, monkeypatch):
    monkeypatch.chdir(copy_store.parent)
    ref = resolve_ref("multi-B-train", Path("store"))
    assert ref.path.is_absolute() and ref.path == _version(copy_store)


def test_version_folder_outside_a_store_is_hashed_without_a_cache(copy_store, tmp_path):
    loose = tmp_path / "loose-copy"
    shutil.copytree(_version(copy_store), loose)
    ref = resolve_ref(str(loose))
    man = load_manifest(loose / "manifest.json")
    assert verify_shard_bytes(ref, man) == 3
    assert verify_shard_bytes(ref, man) == 3
    assert not (tmp_path / CACHE_NAME).exists() and not (loose.parent.parent / CACHE_NAME).exists()


@pytest.mark.parametrize("name", ["../x", "/abs", "..", "a\\b", ""])
def test_default_run_folder_names_are_one_plain_component(name):
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.common.runs import run_path

    with pytest.raises(UsageError):
        run_path(Path("runs") / "grasp", name)
    assert run_path(Path("runs"), "multi-B-train-v1--bb--smoke") == Path("runs") / "multi-B-train-v1--bb--smoke"


def test_default_declutter_folder_follows_graspnerf_runs(monkeypatch, tmp_path):
    from graspnerf_cli.grasping.evaluation.declutter import default_declutter_dir

    monkeypatch.setenv("GRASPNERF_RUNS", str(tmp_path / "elsewhere"))
    got = default_declutter_dir(tmp_path / "grasp" / "multi-multi", "B", "gradient", 3)
    assert got == tmp_path / "elsewhere" / "declutter" / "multi-multi--B--gradient-3v"
    monkeypatch.delenv("GRASPNERF_RUNS")
    assert (
        default_declutter_dir(None, "single", "oracle", 1) == Path("runs") / "declutter" / "oracle--single--oracle-1v"
    )
