"""Reliability (run folders): `--out` deletes only a run of its own kind; one stage per folder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from grasp_fixtures import invoke

from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.common.locks import FolderLock
from graspnerf_cli.common.runs import RUN_MARKER, RunDir

ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1]), "OMP_NUM_THREADS": "1"}


def _pretrain(data, out, *extra):
    return invoke("pretrain", "--preset", "smoke", "--data", data, "--out", out, *extra)


def test_out_with_foreign_files_is_refused_and_kept(multi_dataset, tmp_path):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "thesis.txt").write_text("x")
    for extra in ((), ("--force",), ("--resume",)):
        res = _pretrain(multi_dataset.path, victim, *extra)
        assert res.exit_code == 2, res.output
        assert str(victim) in res.stderr and "refusing" in res.stderr
        assert "Traceback" not in res.output
    assert sorted(p.name for p in victim.iterdir()) == ["thesis.txt"]
    assert (victim / "thesis.txt").read_text() == "x"


def test_out_that_is_the_dataset_store_or_a_version_is_refused(multi_dataset, dataset_store):
    before = sorted(str(p.relative_to(dataset_store)) for p in dataset_store.rglob("*"))
    for out in (dataset_store, multi_dataset.path, multi_dataset.path.parent):
        res = _pretrain(multi_dataset.path, out, "--force")
        assert res.exit_code == 2, res.output
        assert str(out) in res.stderr
    after = sorted(str(p.relative_to(dataset_store)) for p in dataset_store.rglob("*"))
    assert after == before
    assert "'dataset' manifest" in _pretrain(multi_dataset.path, multi_dataset.path, "--force").stderr


def test_out_that_is_a_file(multi_dataset, tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("keep")
    res = _pretrain(multi_dataset.path, f)
    assert res.exit_code == 2 and "is a file" in res.stderr
    assert f.read_text() == "keep"


def test_force_redoes_only_a_run_of_the_same_kind(tmp_path):
    run = RunDir(tmp_path / "r")
    assert run.prepare("fp1", kind="backbone", force=False, resume=False) == "fresh"
    (run.path / "manifest.json").write_text(json.dumps({"kind": "backbone", "fingerprint": "fp1"}))
    run.release()
    with pytest.raises(UsageError, match="'backbone' manifest, not a transfer run"):
        RunDir(run.path).prepare("fp2", kind="grasp_model", force=True, resume=False)
    assert (run.path / "manifest.json").is_file()
    again = RunDir(run.path)
    assert again.prepare("fp1", kind="backbone", force=False, resume=False) == "skip"
    again.release()
    assert again.prepare("fp1", kind="backbone", force=True, resume=False) == "fresh"
    assert not (run.path / "manifest.json").exists()
    assert json.loads((run.path / RUN_MARKER).read_text())["kind"] == "backbone"
    again.release()


def test_unfinished_run_of_another_kind_is_not_touched(tmp_path):
    run = RunDir(tmp_path / "r")
    run.prepare("fp", kind="eval", force=False, resume=False)
    run.release()
    (run.path / "results.jsonl").write_text("{}\n")
    with pytest.raises(UsageError, match="evaluate run"):
        RunDir(run.path).prepare("fp", kind="backbone", force=True, resume=False)
    assert (run.path / "results.jsonl").is_file()


def test_empty_folder_is_used_and_nothing_is_created_in_a_refused_one(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    run = RunDir(empty)
    assert run.prepare("fp", kind="backbone", force=False, resume=False) == "fresh"
    run.release()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "a.txt").write_text("a")
    with pytest.raises(UsageError):
        RunDir(foreign).prepare("fp", kind="backbone", force=True, resume=True)
    assert [p.name for p in foreign.iterdir()] == ["a.txt"]  # no lock file, no marker


def test_resume_without_checkpoint_starts_fresh_without_old_metrics(tmp_path):
    run = RunDir(tmp_path / "r")
    run.prepare("fp", kind="backbone", force=False, resume=False)
    run.log_metrics({"step": 1, "loss": 9.0})
    run.release()
    assert run.prepare("fp", kind="backbone", force=False, resume=True) == "fresh"
    assert run.read_metrics() == []
    run.release()


def test_second_stage_on_a_locked_folder_exits_2_naming_the_pid(multi_dataset, tmp_path):
    out = tmp_path / "run"
    holder = RunDir(out)
    holder.prepare("fp", kind="backbone", force=False, resume=False)
    try:
        with pytest.raises(UsageError, match=f"locked by pid {os.getpid()}"):
            RunDir(out).prepare("fp", kind="backbone", force=False, resume=False)
        res = _pretrain(multi_dataset.path, out)
        assert res.exit_code == 2 and f"locked by pid {os.getpid()}" in res.stderr
    finally:
        holder.release()
    assert RunDir(out).prepare("fp", kind="backbone", force=False, resume=False) == "fresh"


def _lock_holder(folder: Path) -> subprocess.Popen:
    code = (
        "import sys, time; from graspnerf_cli.common.locks import FolderLock;"
        "l = FolderLock(sys.argv[1]).acquire(); print('locked', flush=True); time.sleep(60)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, str(folder)], env=ENV, stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_lock_of_another_process_blocks_and_a_sigkilled_holder_does_not(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    proc = _lock_holder(folder)
    try:
        with pytest.raises(UsageError, match=f"locked by pid {proc.pid}"):
            FolderLock(folder).acquire()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    t0 = time.monotonic()
    with FolderLock(folder):  # the kernel dropped the dead holder's lock: no stale lock
        assert time.monotonic() - t0 < 1
