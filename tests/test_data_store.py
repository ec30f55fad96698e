"""The versioned store: determinism across workers, reuse, new versions, interrupted runs, REFs, seeds."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from graspnerf_cli.common.atomic import sha256_file
from graspnerf_cli.common.errors import UsageError, ValidationError
from graspnerf_cli.data import episode_seed, generate_dataset, open_dataset, resolve_ref
from graspnerf_cli.data.manifest import MAX_EPISODES


def _hashes(folder: Path) -> list[str]:
    return [sha256_file(p) for p in sorted(folder.glob("shard-*.h5"))]


def test_shards_byte_identical_whatever_the_worker_count(tmp_path, make_generation_config):
    cfg = make_generation_config("B", 2, shard_size=3)  # 10 scenes -> 4 shards, episodes span shards
    one = generate_dataset(cfg, tmp_path / "w1", workers=1)
    two = generate_dataset(cfg, tmp_path / "w2", workers=2)
    assert len(_hashes(one.ref.path)) == 4
    assert _hashes(one.ref.path) == _hashes(two.ref.path)
    assert [s.sha256 for s in one.manifest.shards] == _hashes(one.ref.path)
    assert one.manifest.dataset_fingerprint == two.manifest.dataset_fingerprint


def test_identical_config_reuses_the_version_and_a_different_one_makes_v2(tmp_path, make_generation_config):
    cfg = make_generation_config("single", 2)
    first = generate_dataset(cfg, tmp_path)
    mtime = (first.ref.path / "manifest.json").stat().st_mtime_ns
    again = generate_dataset(cfg, tmp_path)
    assert again.reused and str(again.ref) == "single-train@v1"
    assert (first.ref.path / "manifest.json").stat().st_mtime_ns == mtime  # nothing rewritten

    other = generate_dataset(make_generation_config("single", 2, seed=7), tmp_path)
    assert not other.reused and str(other.ref) == "single-train@v2"
    assert _hashes(other.ref.path) != _hashes(first.ref.path)
    assert str(resolve_ref("single-train", tmp_path)) == "single-train@v2"  # bare name = latest
    assert str(resolve_ref("single-train@v1", tmp_path)) == "single-train@v1"
    # and the older config still resolves to its own version
    assert str(generate_dataset(cfg, tmp_path).ref) == "single-train@v1"


class _Interrupt(Exception):
    pass


def test_interrupted_run_leaves_nothing_visible_and_rerun_completes(tmp_path, make_generation_config):
    cfg = make_generation_config("B", 2, shard_size=4)  # 3 shards

    def stop_after_first(index: int) -> None:
        if index == 0:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        generate_dataset(cfg, tmp_path / "store", on_shard_written=stop_after_first)
    name_dir = tmp_path / "store" / cfg.name
    assert not (name_dir / "v1").exists()
    assert sorted(p.name for p in name_dir.iterdir()) == [".lock", ".v1.partial"]  # .lock: one writer per name
    partial = name_dir / ".v1.partial"
    assert sorted(p.name for p in partial.glob("*.h5")) == ["shard-00000.h5"]
    assert not list(partial.glob("*.tmp"))
    with pytest.raises(UsageError, match="no complete version"):
        resolve_ref(cfg.name, tmp_path / "store")

    done = generate_dataset(cfg, tmp_path / "store")
    assert str(done.ref) == "multi-B-train@v1" and done.resumed_shards == 1 and not done.reused
    assert sorted(p.name for p in name_dir.iterdir()) == [".lock", "v1"]
    reference = generate_dataset(cfg, tmp_path / "fresh")
    assert _hashes(done.ref.path) == _hashes(reference.ref.path)


def test_damaged_leftovers_of_a_killed_run_are_redone_on_resume(tmp_path, make_generation_config):
    cfg = make_generation_config("single", 3, shard_size=1)

    def stop(index: int) -> None:
        if index == 1:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        generate_dataset(cfg, tmp_path, on_shard_written=stop)
    partial = tmp_path / cfg.name / ".v1.partial"
    (partial / "shard-00001.h5").write_bytes(b"garbage")  # e.g. a disk problem
    (partial / ".shard-00002.h5.abc.tmp").write_bytes(b"half")  # left by a process killed mid-write
    done = generate_dataset(cfg, tmp_path)
    assert done.resumed_shards == 1
    assert sorted(p.name for p in done.ref.path.iterdir()) == ["manifest.json"] + [
        f"shard-0000{i}.h5" for i in range(3)
    ]
    assert _hashes(done.ref.path) == _hashes(generate_dataset(cfg, tmp_path / "fresh").ref.path)


def test_refs_by_path_and_unknown_refs(multi_dataset, dataset_store):
    assert resolve_ref(multi_dataset.path).path == multi_dataset.path.resolve()
    assert str(resolve_ref(multi_dataset.path.parent)) == multi_dataset.ref  # name folder -> latest
    with pytest.raises(UsageError, match="no version v9"):
        resolve_ref("multi-B-train@v9", dataset_store)
    with pytest.raises(UsageError, match="no dataset 'nope'"):
        resolve_ref("nope", dataset_store)
    copied = open_dataset(multi_dataset.path)  # a path works without a store
    assert copied.ref == multi_dataset.ref and len(copied) == len(multi_dataset)
    copied.close()


def test_moved_version_folder_still_opens(tmp_path, single_dataset):
    moved = shutil.copytree(single_dataset.path, tmp_path / "elsewhere")
    with open_dataset(moved) as ds:
        assert ds.ref == single_dataset.ref and ds.fingerprint == single_dataset.fingerprint


def test_train_and_test_seeds_never_overlap():
    train = {episode_seed("train", s, e) for s in range(20) for e in range(500)}
    test = {episode_seed("test", s, e) for s in range(20) for e in range(500)}
    assert len(train) == len(test) == 20 * 500 and not train & test
    # the extreme corners of the allowed ranges stay distinct too
    assert episode_seed("train", 1, 0) != episode_seed("train", 0, MAX_EPISODES - 1)
    assert episode_seed("test", 0, 0) != episode_seed("train", 0, 0)


def test_test_split_scenes_differ_from_train(tmp_path, make_generation_config):
    train = generate_dataset(make_generation_config("single", 2), tmp_path)
    test = generate_dataset(make_generation_config("single", 2, split="test"), tmp_path)
    assert str(test.ref) == "single-test@v1"
    with open_dataset(train.ref.path) as a, open_dataset(test.ref.path) as b:
        assert all(not (a[i].obj_position == b[i].obj_position).all() for i in range(2))


def _flip_colour_byte(shard: Path) -> None:
    """The lowest bit of an object's colour: the shard stays readable, well formed and finite; only its
    bytes differ (a structure check alone would adopt it)."""
    import h5py

    from graspnerf_cli.data.shardio import structure_problems

    with h5py.File(shard, "r") as h5:
        offset = h5["obj_color"].id.get_offset()  # contiguous, uncompressed
    shard.chmod(0o644)
    with open(shard, "r+b") as f:
        f.seek(offset)
        b = f.read(1)
        f.seek(offset)
        f.write(bytes([b[0] ^ 0x01]))
    with h5py.File(shard, "r") as h5:
        assert not structure_problems(h5, scenes=h5["rgb"].shape[0],
                                      image_size=h5["rgb"].shape[2:4], images=True)  # fmt: skip


def _interrupted_after(cfg, store: Path, index: int) -> Path:
    """The .partial folder of a run of ``cfg`` stopped right after shard ``index`` was written."""

    def stop(i: int) -> None:
        if i == index:
            raise _Interrupt

    with pytest.raises(_Interrupt):
        generate_dataset(cfg, store, on_shard_written=stop)
    return store / cfg.name / ".v1.partial"


def test_a_resumed_run_rehashes_the_shards_it_adopts(tmp_path, make_generation_config):
    cfg = make_generation_config("single", 3, shard_size=1)
    partial = _interrupted_after(cfg, tmp_path, 1)
    assert (partial / ".shard-00000.h5.sha256").read_text().strip() == sha256_file(partial / "shard-00000.h5")
    _flip_colour_byte(partial / "shard-00001.h5")
    done = generate_dataset(cfg, tmp_path)
    assert done.resumed_shards == 1  # shard 0 adopted; the changed shard 1 generated again
    assert sorted(p.name for p in done.ref.path.iterdir()) == ["manifest.json"] + [
        f"shard-0000{i}.h5" for i in range(3)
    ]  # no hash notes left in the version
    fresh = generate_dataset(cfg, tmp_path / "fresh")
    assert _hashes(done.ref.path) == _hashes(fresh.ref.path)
    assert [s.sha256 for s in done.manifest.shards] == _hashes(fresh.ref.path)


def test_a_shard_without_its_hash_note_is_generated_again(tmp_path, make_generation_config):
    cfg = make_generation_config("single", 2, shard_size=1)
    partial = _interrupted_after(cfg, tmp_path, 0)
    (partial / ".shard-00000.h5.sha256").unlink()  # e.g. killed between the shard's rename and its note
    _flip_colour_byte(partial / "shard-00000.h5")
    done = generate_dataset(cfg, tmp_path)
    assert done.resumed_shards == 0
    assert _hashes(done.ref.path) == _hashes(generate_dataset(cfg, tmp_path / "fresh").ref.path)


def test_a_version_slot_that_is_a_link_is_named_as_one(tmp_path, make_generation_config):
    cfg = make_generation_config("single", 1)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (tmp_path / "store" / cfg.name).mkdir(parents=True)
    (tmp_path / "store" / cfg.name / "v1").symlink_to(elsewhere)
    with pytest.raises(ValidationError, match="v1 is a symbolic link, where this version's folder goes") as exc:
        generate_dataset(cfg, tmp_path / "store")
    assert "remove the link" in exc.value.hint
    assert list(elsewhere.iterdir()) == []
    assert sorted(p.name for p in (tmp_path / "store" / cfg.name).iterdir() if not p.name.startswith(".")) == ["v1"]
