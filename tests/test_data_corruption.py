"""Damaged datasets are caught: bit flips, truncation, wrong schema versions, bad manifests."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import pytest

from graspnerf_cli.common.errors import DataCorruptionError, ValidationError
from graspnerf_cli.data import SCHEMA_VERSION, open_dataset, verify_dataset


@pytest.fixture
def copy_store(tmp_path, multi_dataset) -> Path:
    """A private copy of multi-B-train@v1 (3 shards) that a test may damage."""
    shutil.copytree(multi_dataset.path, tmp_path / "multi-B-train" / "v1")
    return tmp_path


def _shard(store: Path, i: int) -> Path:
    return store / "multi-B-train" / "v1" / f"shard-{i:05d}.h5"


def test_intact_copy_verifies(copy_store):
    report = verify_dataset("multi-B-train", copy_store)
    assert report.ok and len(report.shards) == 3
    report.raise_if_bad()


def test_verify_names_the_bit_flipped_shard(copy_store):
    path = _shard(copy_store, 1)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10  # one bit inside the compressed image chunks
    path.write_bytes(bytes(data))
    report = verify_dataset("multi-B-train@v1", copy_store)
    assert [s.ok for s in report.shards] == [True, False, True]
    with pytest.raises(DataCorruptionError, match="shard-00001.h5: sha256") as exc:
        report.raise_if_bad()
    assert exc.value.exit_code == 3


def test_truncated_shard_fails_verify_and_open(copy_store):
    path = _shard(copy_store, 2)
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(DataCorruptionError, match=r"shard-00002.h5: size \d+ bytes, manifest says"):
        verify_dataset("multi-B-train", copy_store).raise_if_bad()
    with pytest.raises(DataCorruptionError, match="shard-00002.h5 is unreadable"):
        open_dataset("multi-B-train", copy_store)


def test_missing_shard_is_named(copy_store):
    _shard(copy_store, 0).unlink()
    with pytest.raises(DataCorruptionError, match="shard-00000.h5: shard file is missing"):
        verify_dataset("multi-B-train", copy_store).raise_if_bad()


def test_wrong_shard_schema_version_is_a_validation_error(copy_store):
    with h5py.File(_shard(copy_store, 0), "r+") as h5:
        h5.attrs["schema_version"] = SCHEMA_VERSION + 1
    with pytest.raises(ValidationError, match=f"schema version {SCHEMA_VERSION + 1}") as exc:
        open_dataset("multi-B-train", copy_store)
    assert "shard-00000.h5" in str(exc.value) and str(SCHEMA_VERSION) in str(exc.value)
    with pytest.raises(ValidationError, match="shard-00000.h5: schema version"):
        verify_dataset("multi-B-train", copy_store).raise_if_bad()


def _edit_manifest(store: Path, edit) -> Path:
    path = store / "multi-B-train" / "v1" / "manifest.json"
    raw = json.loads(path.read_text())
    edit(raw)
    path.write_text(json.dumps(raw))
    return path


def test_manifest_of_a_newer_schema_is_rejected(copy_store):
    _edit_manifest(copy_store, lambda m: m.update(schema_version=SCHEMA_VERSION + 1))
    with pytest.raises(
        ValidationError, match=r"manifest.json has schema version 2, but this graspnerf reads schema version 1"
    ):
        open_dataset("multi-B-train", copy_store)


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda m: m.pop("shards"), "field shards: Field required"),
        (lambda m: m["totals"].update(scenes="many"), "field totals.scenes"),
        (lambda m: m.update(surprise=1), "field surprise: Extra inputs"),
        (lambda m: m["config"].update(set="Z"), "field config.set"),
        (lambda m: m["shards"][0].update(sha256="abc"), "field shards.0.sha256"),
    ],
)
def test_malformed_manifest_names_file_and_field(copy_store, edit, field):
    _edit_manifest(copy_store, edit)
    with pytest.raises(ValidationError, match="manifest.json: " + field):
        open_dataset("multi-B-train", copy_store)


def test_manifest_that_is_not_json(copy_store):
    (copy_store / "multi-B-train" / "v1" / "manifest.json").write_text("{not json")
    with pytest.raises(ValidationError, match="manifest.json: not valid JSON"):
        verify_dataset("multi-B-train", copy_store)


def test_mismatched_manifests_are_rejected(copy_store):
    _edit_manifest(copy_store, lambda m: m.update(version=3))  # copied from another version's folder
    with pytest.raises(ValidationError, match="manifest is for multi-B-train@v3 but sits in multi-B-train/v1"):
        open_dataset("multi-B-train", copy_store)
    _edit_manifest(copy_store, lambda m: m.update(version=1))
    _edit_manifest(copy_store, lambda m: m["config"].update(seed=5))  # config edited after generation
    with pytest.raises(ValidationError, match="config_fingerprint does not match"):
        open_dataset("multi-B-train", copy_store)


def test_manifest_scene_count_differing_from_the_shard(copy_store):
    def edit(m):
        m["shards"][0]["scenes"] = 3
        m["shards"][1]["scenes"] = 5

    _edit_manifest(copy_store, edit)
    with pytest.raises(DataCorruptionError, match="shard-00000.h5: attribute scene_count is 4, manifest says 3"):
        open_dataset("multi-B-train", copy_store)
