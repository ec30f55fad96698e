"""evaluate keeps every finished scene in its run folder: interrupted after scene k, a plain re-run
continues at scene k + 1 and its results.jsonl is byte for byte an uninterrupted run's; a torn last line
is discarded, a damaged one is exit 3, and the finished scenes of another config are never mixed in."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graspnerf_cli.common.cli_support import interrupt_message
from graspnerf_cli.common.journal import Journal, read_journal
from graspnerf_cli.common.runs import JOURNAL

ROOT = Path(__file__).resolve().parents[1]
# Every run here is a subprocess with one thread, so results.jsonl can be compared byte for byte.
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
SCENES = 10  # the multi_dataset fixture


def _args(model, data, out, *extra) -> list[str]:
    return ["evaluate", "--model", str(model), "--data", str(data), "--preset", "smoke", "--device", "cpu",
            "--out", str(out), *map(str, extra)]  # fmt: skip


def _run(args: list[str], timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "graspnerf_cli", *args], capture_output=True, text=True, timeout=timeout, env=ENV
    )


def _entries(run: Path) -> list[bytes]:
    """The complete scene lines of a run's journal (the header and any torn tail left out)."""
    data = (run / JOURNAL).read_bytes()
    return data.split(b"\n")[1:-1]


@pytest.fixture(scope="module")
def reference(smoke_grasp_model, multi_dataset, tmp_path_factory) -> Path:
    """An uninterrupted evaluation of all ten scenes."""
    out = tmp_path_factory.mktemp("resume") / "reference"
    proc = _run(_args(smoke_grasp_model, multi_dataset.path, out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not (out / JOURNAL).exists()  # a finished run keeps results.jsonl only
    return out


@pytest.fixture(scope="module")
def interrupted(smoke_grasp_model, multi_dataset, tmp_path_factory) -> tuple[Path, str]:
    """The same evaluation, interrupted with Ctrl-C (SIGINT) once two scenes are on disk: (run, stderr)."""
    out = tmp_path_factory.mktemp("resume") / "interrupted"
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspnerf_cli", *_args(smoke_grasp_model, multi_dataset.path, out)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # a background job may inherit SIG_IGN
    )
    t0 = time.monotonic()
    while not ((out / JOURNAL).exists() and len(_entries(out)) >= 2):
        assert proc.poll() is None, proc.stderr.read()[-3000:]
        assert time.monotonic() - t0 < 300, "no scene finished in time"
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert not (out / "manifest.json").exists() and not (out / "results.jsonl").exists()
    return out, err


def _copy(run: Path, to: Path) -> Path:
    shutil.copytree(run, to)
    (to / ".lock").unlink(missing_ok=True)
    return to


def test_the_interrupt_message_names_the_command_that_continues(interrupted) -> None:
    run, err = interrupted
    k = len(_entries(run))
    assert 2 <= k < SCENES
    assert f"evaluate: interrupted; {k} of {SCENES} scenes kept in {run / JOURNAL}" in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("interrupted: the finished scenes are kept in the run folder; `graspnerf evaluate --model")
    assert f"--out {run}`" in last and last.endswith("continues at the first missing scene")


def test_a_rerun_continues_at_the_first_missing_scene_with_the_same_bytes(
    interrupted, reference, smoke_grasp_model, multi_dataset, tmp_path
) -> None:
    run = _copy(interrupted[0], tmp_path / "run")
    k = len(_entries(run))
    proc = _run(_args(smoke_grasp_model, multi_dataset.path, run))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"{k} of {SCENES} scenes kept in {JOURNAL}, starting at scene {k + 1}/{SCENES} (#{k})" in proc.stderr
    done = [line.split()[2] for line in proc.stderr.splitlines() if line.startswith("evaluate: scene ")]
    assert done == [f"{n}/{SCENES}" for n in range(k + 1, SCENES + 1)]  # the kept scenes are not redone
    assert (run / "results.jsonl").read_bytes() == (reference / "results.jsonl").read_bytes()
    assert [json.loads(t)["scene"] for t in (run / "timings.jsonl").read_text().splitlines()] == list(range(SCENES))
    assert not (run / JOURNAL).exists()
    assert proc.stdout.strip().splitlines()[-1] == str(run)
    again = _run(_args(smoke_grasp_model, multi_dataset.path, run))  # finished: an identical re-run skips
    assert again.returncode == 0 and "is up to date" in again.stderr


def test_a_line_torn_by_a_kill_is_discarded_and_its_scene_redone(
    interrupted, reference, smoke_grasp_model, multi_dataset, tmp_path
) -> None:
    run = _copy(interrupted[0], tmp_path / "run")
    entries = _entries(run)
    data = (run / JOURNAL).read_bytes()
    cut = len(data) - len(entries[-1]) // 2 - 1  # the last scene's line, cut in the middle: a kill mid-write
    (run / JOURNAL).write_bytes(data[:cut])
    k = len(entries) - 1
    proc = _run(_args(smoke_grasp_model, multi_dataset.path, run))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert f"{k} of {SCENES} scenes kept" in proc.stderr and f"starting at scene {k + 1}/{SCENES}" in proc.stderr
    assert "discarded a torn last line" in proc.stderr
    assert (run / "results.jsonl").read_bytes() == (reference / "results.jsonl").read_bytes()


def test_a_damaged_complete_line_is_corrupt_data(interrupted, smoke_grasp_model, multi_dataset, tmp_path) -> None:
    run = _copy(interrupted[0], tmp_path / "run")
    lines = (run / JOURNAL).read_bytes().split(b"\n")
    lines[1] = lines[1][: len(lines[1]) // 2]  # the first scene's line, cut, but followed by the next one
    (run / JOURNAL).write_bytes(b"\n".join(lines))
    proc = _run(_args(smoke_grasp_model, multi_dataset.path, run))
    assert proc.returncode == 3, proc.stderr[-3000:]
    assert f"{run / JOURNAL} line 2 is not a JSON object" in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_the_finished_scenes_of_another_config_are_never_mixed_in(
    interrupted, smoke_grasp_model, multi_dataset, tmp_path
) -> None:
    run = _copy(interrupted[0], tmp_path / "run")
    before = (run / JOURNAL).read_bytes()
    other = ["--seed", "7", "--scenes", "0,1"]
    refused = _run(_args(smoke_grasp_model, multi_dataset.path, run, *other))
    assert refused.returncode == 2, refused.stderr[-3000:]
    assert "holds an unfinished evaluate run of another config or inputs" in refused.stderr
    assert "--force to start over" in refused.stderr and (run / JOURNAL).read_bytes() == before
    forced = _run(_args(smoke_grasp_model, multi_dataset.path, run, *other, "--force"))
    assert forced.returncode == 0, forced.stderr[-3000:]
    assert "continuing" not in forced.stderr and "evaluate: scene 1/2 (#0)" in forced.stderr
    clean = tmp_path / "clean"
    assert _run(_args(smoke_grasp_model, multi_dataset.path, clean, *other)).returncode == 0
    results = (run / "results.jsonl").read_bytes()
    assert results == (clean / "results.jsonl").read_bytes()
    kept = [json.loads(e)["result"] for e in before.split(b"\n")[1:3]]
    assert [json.loads(line) for line in results.splitlines()] != kept  # seed 7's scenes, not the journal's


def test_torchrun_reevaluates_every_scene_and_gives_the_same_bytes(
    interrupted, reference, smoke_grasp_model, multi_dataset, tmp_path
) -> None:
    run = _copy(interrupted[0], tmp_path / "run")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           "-m", "graspnerf_cli", *_args(smoke_grasp_model, multi_dataset.path, run)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=ENV)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "are not reused over several processes" in proc.stderr and "rank 1/2: 5 of 10 scenes" in proc.stderr
    assert (run / "results.jsonl").read_bytes() == (reference / "results.jsonl").read_bytes()
    assert not (run / JOURNAL).exists()


def test_interrupt_messages_say_what_each_stage_keeps() -> None:
    assert interrupt_message("evaluate", ["evaluate", "--data", "d", "--force"]) == (
        "the finished scenes are kept in the run folder; `graspnerf evaluate --data d` continues at the first "
        "missing scene"
    )
    assert "keeps no finished scenes, so re-running it starts again" in interrupt_message("evaluate", [], 4)
    assert "`graspnerf transfer --data 'a b' --resume` continues from it" in interrupt_message(
        "transfer", ["transfer", "--data", "a b", "--force"]
    )
    assert "`torchrun ... -m graspnerf_cli pretrain --resume`" in interrupt_message("pretrain", ["pretrain"], 2)
    assert "`graspnerf gen-scenes --set B` continues with the missing shards" in interrupt_message(
        "gen-scenes", ["gen-scenes", "--set", "B"]
    )
    assert "`graspnerf evaluate` with the same options (without --force)" in interrupt_message("evaluate", ["x"])
    assert interrupt_message("declutter", ["declutter"]) == (
        "nothing half-written was left; declutter keeps no partial work, so re-running it starts again"
    )


def test_journal_keeps_complete_lines_and_cuts_a_torn_tail(tmp_path) -> None:
    path = tmp_path / "j.jsonl"
    assert read_journal(path, "eval") is None
    journal = Journal.open(path, "eval", "fp", None)
    journal.append_line('{"a": 1}')
    journal.close()
    with open(path, "ab") as f:
        f.write(b'{"a": ')  # torn
    state = read_journal(path, "eval")
    assert state is not None and state.fingerprint == "fp" and state.entries == ['{"a": 1}'] and state.torn_tail
    journal = Journal.open(path, "eval", "fp", state)
    journal.append_line('{"a": 2}')
    journal.close()
    assert path.read_bytes() == b'{"journal": "eval", "fingerprint": "fp"}\n{"a": 1}\n{"a": 2}\n'
    path.write_bytes(b'{"journal": "eval", "finger')  # killed while writing the header: nothing kept
    assert read_journal(path, "eval") is None
