"""Files graspnerf writes never land on files it does not own: lock files that are links, leftovers of a
kill, outputs (--out, --png) aimed at the store or a run folder, and schema export's folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch
from grasp_fixtures import invoke

from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.common.locks import FolderLock
from graspnerf_cli.common.runs import RUN_MARKER, RunDir

GEN = ["gen-scenes", "--set", "single", "--episodes", "1", "--image-size", "64x80"]


def _victim(tmp_path: Path) -> Path:
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    return victim


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_a_lock_file_that_is_a_link_is_refused_and_its_target_kept(tmp_path, link):
    victim = _victim(tmp_path)
    folder = tmp_path / "run"
    folder.mkdir()
    (os.symlink if link == "symlink" else os.link)(victim, folder / ".lock")
    with pytest.raises(UsageError, match="lock file .* is a (symbolic|hard) link"):
        FolderLock(folder).acquire()
    with pytest.raises(UsageError, match="refusing to write through it"):
        RunDir(folder).prepare("fp", kind="backbone", force=True, resume=False)
    assert victim.read_text() == "precious\n"


def test_gen_scenes_refuses_a_symlinked_lock_in_the_dataset_folder(tmp_path):
    victim = _victim(tmp_path)
    store = tmp_path / "store"
    (store / "single-train").mkdir(parents=True)
    (store / "single-train" / ".lock").symlink_to(victim)
    res = invoke(*GEN, "--out", store)
    assert res.exit_code == 2, res.output
    assert "is a symbolic link" in res.stderr and "Traceback" not in res.output
    assert victim.read_text() == "precious\n"
    assert sorted(p.name for p in (store / "single-train").iterdir()) == [".lock"]


def test_a_marker_temporary_left_by_a_kill_is_cleaned_and_the_run_proceeds(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / ".lock").write_text("")
    # what a SIGKILL between writing the marker's temporary and renaming it leaves behind
    (folder / f".{RUN_MARKER}.k2x_9abc.tmp").write_text('{"kind": "eval"')
    run = RunDir(folder)
    assert run.prepare("fp", kind="eval", force=False, resume=False) == "fresh"
    run.release()
    assert sorted(p.name for p in folder.iterdir()) == sorted([".lock", RUN_MARKER])
    assert json.loads((folder / RUN_MARKER).read_text())["kind"] == "eval"


def test_a_folder_named_like_a_marker_temporary_is_not_deleted(tmp_path):
    folder = tmp_path / "run"
    keep = folder / f".{RUN_MARKER}.abcdefgh.tmp"
    keep.mkdir(parents=True)
    (keep / "notes.txt").write_text("x")
    with pytest.raises(UsageError, match="not empty"):
        RunDir(folder).prepare("fp", kind="backbone", force=True, resume=False)
    assert (keep / "notes.txt").read_text() == "x"


@pytest.mark.parametrize("checkpoint", ["not a checkpoint", "tensors without a fingerprint"])
def test_force_keeps_a_user_folder_that_only_looks_like_an_old_unfinished_run(tmp_path, checkpoint):
    folder = tmp_path / "mine"
    (folder / "checkpoints").mkdir(parents=True)
    (folder / "metrics.jsonl").write_text('{"step": 1}\n')
    ckpt = folder / "checkpoints" / "ckpt-1.pt"
    if checkpoint == "not a checkpoint":
        ckpt.write_bytes(b"my own data")
    else:
        torch.save({"w": torch.zeros(2)}, ckpt)
    before = ckpt.read_bytes()
    with pytest.raises(UsageError, match="refusing to delete"):
        RunDir(folder).prepare("fp", kind="backbone", force=True, resume=False)
    assert ckpt.read_bytes() == before and (folder / "metrics.jsonl").is_file()


def test_an_old_unfinished_run_is_recognised_by_its_checkpoint(tmp_path):
    folder = tmp_path / "old"
    (folder / "checkpoints").mkdir(parents=True)
    (folder / "metrics.jsonl").write_text('{"step": 1}\n')
    torch.save({"step": 1, "fingerprint": "fp", "model": {}}, folder / "checkpoints" / "ckpt-00000001.pt")
    run = RunDir(folder)
    assert run.prepare("fp", kind="backbone", force=False, resume=True) == "resume"
    run.release()


def _no_file_writes() -> None:
    """In the child: every file write fails with EFBIG, exactly where a read-only or full store fails."""
    import resource
    import signal

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))


def test_a_store_that_cannot_be_written_is_verified_without_the_cache(tmp_path, multi_dataset):
    import shutil
    import subprocess
    import sys

    store = tmp_path / "store"
    shutil.copytree(multi_dataset.path, store / "multi-B-train" / "v1")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1]), "OMP_NUM_THREADS": "1"}
    args = ["execute", "--data", "multi-B-train", "--scene", "0", "--grasp", "0.5", "0.0", "0.05"]
    env["GRASPNERF_DATASETS"] = str(store)
    for _ in range(2):  # nothing is remembered: the second open hashes and warns again
        res = subprocess.run(
            [sys.executable, "-m", "graspnerf_cli", *args], env=env, capture_output=True, text=True,
            preexec_fn=_no_file_writes, timeout=300,
        )  # fmt: skip
        assert res.returncode == 0, res.stderr
        warnings = [ln for ln in res.stderr.splitlines() if "verification cache" in ln]
        assert len(warnings) == 1 and warnings[0].startswith("warning: cannot write"), res.stderr
        assert "Traceback" not in res.stderr
    assert not (store / ".verified-shards.json").exists()


@pytest.fixture
def owned(tmp_path, multi_dataset, smoke_grasp_model):
    """A copy of a dataset store and of a grasp-model run: every file in them belongs to graspnerf."""
    import shutil

    store = tmp_path / "store"
    shutil.copytree(multi_dataset.path, store / "multi-B-train" / "v1")
    run = tmp_path / "model"
    shutil.copytree(smoke_grasp_model, run)
    files = sorted(p for p in [*store.rglob("*"), *run.rglob("*")] if p.is_file())
    return store, run, {p: p.read_bytes() for p in files}


def _target(owned, which: str) -> Path:
    store, run, _ = owned
    version = store / "multi-B-train" / "v1"
    return {
        "dataset manifest": version / "manifest.json",
        "shard": version / "shard-00000.h5",
        "new file in a version": version / "grasps.json",
        "new file in a dataset folder": store / "multi-B-train" / "notes.png",
        "run manifest": run / "manifest.json",
        "weights": run / "weights.safetensors",
        "new file in a run": run / "heatmap.png",
    }[which]


TARGETS = ["dataset manifest", "shard", "new file in a version", "new file in a dataset folder", "run manifest",
           "weights", "new file in a run"]  # fmt: skip


@pytest.mark.parametrize("which", TARGETS)
def test_no_output_file_lands_in_the_store_or_a_run(owned, single_dataset, which):
    store, run, before = owned
    target = _target(owned, which)
    data = single_dataset.path
    commands = [
        ["optimize", "--model", run, "--data", data, "--preset", "smoke", "--scenes", "0", "--out", target],
        ["heatmap", "--model", run, "--data", data, "--scene", "0", "--png", target],
        ["datasets", "show", "multi-B-train", "--out", store, "--scene", "0", "--png", target.with_suffix(".png")],
    ]
    for args in commands:
        res = invoke(*args)
        assert res.exit_code == 2, (args, res.output)
        assert "refusing to write into it" in res.stderr and "Traceback" not in res.output
    after = {p: p.read_bytes() for p in sorted(p for p in [*store.rglob("*"), *run.rglob("*")] if p.is_file())}
    assert after == before


def test_report_out_and_figures_do_not_write_into_a_run(owned, tmp_path):
    from test_report import make_eval_run

    ev = make_eval_run(tmp_path / "evals", "r1", task="so", head="single-grasp", backbone="no-NeRF", errors=[9.0])
    manifest = (ev / "manifest.json").read_bytes()
    for args in (["--out", ev / "manifest.json"], ["--out", ev / "table.md"], ["--figures", ev / "figs"]):
        res = invoke("report", ev, *args)
        assert res.exit_code == 2 and "refusing to write into it" in res.stderr, res.output
    assert (ev / "manifest.json").read_bytes() == manifest and not (ev / "figs").exists()
    res = invoke("report", ev, "--out", tmp_path / "table.md", "--figures", tmp_path / "figs")
    assert res.exit_code == 0, res.output  # outside graspnerf's folders it writes as before


def test_render_png_cannot_overwrite_a_shard(owned, smoke_backbone, multi_dataset):
    store, _, before = owned
    shard = store / "multi-B-train" / "v1" / "shard-00000.h5"
    res = invoke("render", "--model", smoke_backbone, "--data", multi_dataset.path, "--scene", "0", "--png", shard)
    assert res.exit_code == 2 and "refusing to write into it" in res.stderr, res.output
    assert shard.read_bytes() == before[shard]


@pytest.mark.parametrize("name", [".graspnerf-run.json", ".lock", ".verified-shards.json"])
def test_graspnerf_bookkeeping_files_are_never_an_output(tmp_path, name):
    from graspnerf_cli.common.outputs import check_output_file

    with pytest.raises(UsageError, match="keeps for itself"):
        check_output_file(tmp_path / name, "--png")


def test_schema_export_deletes_only_the_schemas_it_wrote(tmp_path):
    from graspnerf_cli.commands.schema_export import INDEX

    out = tmp_path / "schemas"
    mine = out / "mine.schema.json"
    out.mkdir()
    mine.write_text('{"title": "my own"}')
    assert invoke("schema", "export", "--out", out).exit_code == 0
    index = json.loads((out / INDEX).read_text())
    (out / "retired.schema.json").write_text("{}")  # a schema an earlier export wrote, no longer produced
    (out / INDEX).write_text(json.dumps({**index, "files": [*index["files"], "retired.schema.json"]}))
    assert invoke("schema", "export", "--out", out).exit_code == 0
    assert mine.read_text() == '{"title": "my own"}'
    assert not (out / "retired.schema.json").exists()


def test_gen_scenes_with_an_empty_name_or_through_a_linked_name_folder(tmp_path):
    store = tmp_path / "store"
    res = invoke(*GEN, "--name", "", "--out", store)
    assert res.exit_code == 2 and "invalid dataset name ''" in res.stderr, res.output
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    store.mkdir(exist_ok=True)
    (store / "single-train").symlink_to(elsewhere)
    res = invoke(*GEN, "--out", store)
    assert res.exit_code == 2 and "is a symbolic link" in res.stderr, res.output
    assert list(elsewhere.iterdir()) == []


def test_an_output_under_a_dangling_link_or_a_file_is_refused_before_anything_is_written(tmp_path):
    from graspnerf_cli.common.outputs import check_output_file, check_output_folder

    (tmp_path / "dangling").symlink_to(tmp_path / "missing")
    (tmp_path / "plain.txt").write_text("mine")
    with pytest.raises(UsageError, match="link to a missing folder"):
        check_output_file(tmp_path / "dangling" / "x.json", "--out")
    with pytest.raises(UsageError, match="is a file, not a folder"):
        check_output_file(tmp_path / "plain.txt" / "x.json", "--out")
    with pytest.raises(UsageError, match="link to a missing folder"):
        check_output_folder(tmp_path / "dangling" / "figs", "--figures")
    res = invoke("report", tmp_path, "--out", tmp_path / "dangling" / "report.md")
    assert res.exit_code == 2 and "link to a missing folder" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "missing").exists() and (tmp_path / "plain.txt").read_text() == "mine"
