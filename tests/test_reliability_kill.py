"""Reliability: SIGKILL during gen-scenes, pretrain and transfer (smoke
size), then resume and compare with an uninterrupted run; concurrent gen-scenes; orphaned workers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from grasp_fixtures import invoke
from safetensors.torch import load_file

from graspnerf_cli.common.locks import FolderLock
from graspnerf_cli.common.runs import RunDir

ROOT = Path(__file__).resolve().parents[1]
# The killed runs are compared with in-process runs to 1e-6: give the subprocesses the same number of
# threads as this process, since float32 matmuls can round differently with another thread count.
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": str(torch.get_num_threads())}
GEN = ["gen-scenes", "--set", "B", "--image-size", "64x80", "--shard-size", "1"]


def _cli(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "graspnerf_cli", *map(str, args)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _wait_for(cond, proc: subprocess.Popen | None = None, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process ended (rc {proc.returncode}) first: {proc.stderr.read()[-2000:]}")
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out")
        time.sleep(0.02)


def _kill(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(30) == -signal.SIGKILL


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _shards(version: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(version.glob("shard-*.h5"))}


def test_sigkill_during_gen_scenes_then_rerun_gives_the_same_bytes(tmp_path):
    ref_store, store = tmp_path / "ref", tmp_path / "killed"
    assert invoke(*GEN, "--episodes", "2", "--out", ref_store).exit_code == 0
    proc = _cli(*GEN, "--episodes", "2", "--out", store)
    partial = store / "multi-B-train" / ".v1.partial"
    _wait_for(lambda: (partial / "shard-00001.h5").exists(), proc)
    _kill(proc)
    assert not (store / "multi-B-train" / "v1").exists()  # nothing half-written is visible
    res = invoke(*GEN, "--episodes", "2", "--out", store)
    assert res.exit_code == 0 and "kept from an interrupted run" in res.stderr
    assert not partial.exists()
    assert _shards(store / "multi-B-train" / "v1") == _shards(ref_store / "multi-B-train" / "v1")


def test_workers_die_with_a_sigkilled_parent(tmp_path):
    proc = _cli(*GEN, "--episodes", "3", "--workers", "2", "--out", tmp_path)
    _wait_for(lambda: len(_children(proc.pid)) >= 2, proc)  # killed early: workers just spawned
    kids = _children(proc.pid)
    _kill(proc)
    t0 = time.monotonic()
    while any(_alive(k) for k in kids) and time.monotonic() - t0 < 10:
        time.sleep(0.05)
    assert not any(_alive(k) for k in kids), [k for k in kids if _alive(k)]


def test_parent_death_signal_kills_the_child_without_the_watchdog(tmp_path):
    # The child sets PR_SET_PDEATHSIG only (no watchdog thread); its parent is then SIGKILLed.
    code = (
        "import os, sys, time\n"
        "from graspnerf_cli.data.writer import set_parent_death_signal\n"
        "pid = os.fork()\n"
        "if pid == 0:\n"
        "    assert set_parent_death_signal()\n"
        "    time.sleep(60)\n"
        "    os._exit(0)\n"
        "print(pid, flush=True)\n"
        "time.sleep(60)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], env=ENV, stdout=subprocess.PIPE, text=True)
    child = int(proc.stdout.readline())
    time.sleep(0.3)  # let the child reach its prctl call
    _kill(proc)
    t0 = time.monotonic()
    while _alive(child) and time.monotonic() - t0 < 5:
        time.sleep(0.05)
    assert not _alive(child)


def test_worker_whose_parent_died_before_its_initializer_exits(tmp_path):
    code = "from graspnerf_cli.data.writer import _exit_with_parent; import time; _exit_with_parent(1); time.sleep(30)"
    proc = subprocess.run([sys.executable, "-c", code], env=ENV, timeout=30)
    assert proc.returncode == 1  # its recorded parent (pid 1 here) is not its parent: it stops at once


def test_gen_scenes_on_a_locked_dataset_exits_2_and_leaves_nothing(tmp_path):
    folder = tmp_path / "multi-B-train"
    folder.mkdir()
    with FolderLock(folder):
        res = invoke(*GEN, "--episodes", "1", "--out", tmp_path)
    assert res.exit_code == 2 and f"locked by pid {os.getpid()}" in res.stderr
    assert "Traceback" not in res.output
    assert [p.name for p in folder.iterdir()] == [".lock"]


def test_two_gen_scenes_at_once_give_one_version_and_no_traceback(tmp_path):
    procs = [_cli(*GEN, "--episodes", "2", "--out", tmp_path) for _ in range(2)]
    results = [(p.wait(120), p.stdout.read(), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _, _ in results)
    assert codes in ([0, 0], [0, 2]), results
    for rc, _, err in results:
        assert "Traceback" not in err
        if rc == 2:  # the loser names the holder's pid, or says "another process" if it never saw one
            assert "is locked by" in err and "another graspnerf command is writing it" in err
    names = sorted(p.name for p in (tmp_path / "multi-B-train").iterdir())
    assert names == [".lock", "v1"]  # no stray .v1.partial, no v2


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return load_file(str(run / "weights.safetensors"))


def test_sigkill_during_pretrain_then_resume_equals_uninterrupted(smoke_backbone, multi_dataset, tmp_path):
    out = tmp_path / "bb"
    proc = _cli("pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", out)
    _wait_for(lambda: (out / "checkpoints" / "ckpt-00000002.pt").exists(), proc)
    _kill(proc)
    assert not (out / "manifest.json").exists()
    res = invoke("pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", out, "--resume")
    assert res.exit_code == 0, res.output
    a, b = _weights(smoke_backbone), _weights(out)
    assert a.keys() == b.keys() and all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)
    steps = [r["step"] for r in RunDir(out).read_metrics() if "loss" in r]
    assert steps == sorted(set(steps)) and steps[-1] == 6  # no duplicated lines after the resume


@pytest.mark.parametrize("epochs", [4])
def test_sigkill_during_transfer_then_resume_equals_uninterrupted(smoke_backbone, single_dataset, tmp_path, epochs):
    args = ["transfer", "--backbone", smoke_backbone, "--data", single_dataset.path, "--preset", "smoke"]
    args += ["--set", f"epochs={epochs}"]
    ref = tmp_path / "ref"
    assert invoke(*args, "--out", ref).exit_code == 0
    out = tmp_path / "killed"
    proc = _cli(*args, "--out", out)
    _wait_for(lambda: (out / "checkpoints" / "ckpt-00000002.pt").exists(), proc)
    _kill(proc)
    assert not (out / "manifest.json").exists()
    res = invoke(*args, "--out", out, "--resume")
    assert res.exit_code == 0, res.output
    a, b = _weights(ref), _weights(out)
    assert a.keys() == b.keys() and all(torch.allclose(a[k], b[k], atol=1e-6) for k in a)
