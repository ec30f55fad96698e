"""Reliability: each of these used to end in a traceback; now one line
on stderr and the documented exit code."""

from __future__ import annotations

import errno
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from grasp_fixtures import invoke
from safetensors.torch import save_file

from graspnerf_cli.common.atomic import atomic_path
from graspnerf_cli.common.errors import StorageError
from graspnerf_cli.common.runs import RunDir, write_hash

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}


def _one_line_error(res, code: int, *needles: str) -> None:
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, res.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def _unfinished_copy(run: Path, dest: Path) -> Path:
    shutil.copytree(run, dest)
    (dest / "manifest.json").unlink()
    (dest / "weights.safetensors").unlink()
    return dest


def _transfer_args(backbone, data):
    return ["transfer", "--backbone", backbone, "--data", data, "--preset", "smoke"]


@pytest.mark.parametrize("damage", ["shape", "no_optim", "no_step", "no_trainable", "bad_step"])
def test_transfer_resume_with_a_checkpoint_that_does_not_fit(
    smoke_grasp_model,
    smoke_backbone,
    single_dataset,
    tmp_path,
    damage,
):
    part = _unfinished_copy(smoke_grasp_model, tmp_path / "part")
    path = RunDir(part).latest_checkpoint_path()
    state = torch.load(path, weights_only=True)
    if damage == "shape":
        state["trainable"] = {k: torch.zeros(3) for k in state["trainable"]}
    elif damage == "bad_step":
        state["step"] = 10**6
    else:
        del state[damage.removeprefix("no_")]
    torch.save(state, path)
    write_hash(path)  # a checkpoint written this way (another version): its bytes are as recorded
    res = invoke(*_transfer_args(smoke_backbone, single_dataset.path), "--out", part, "--resume")
    _one_line_error(res, 2, "does not fit this run", str(path))


def test_pretrain_checkpoint_without_step(smoke_backbone, multi_dataset, tmp_path):
    part = _unfinished_copy(smoke_backbone, tmp_path / "part")
    path = RunDir(part).latest_checkpoint_path()
    state = torch.load(path, weights_only=True)
    del state["step"]
    torch.save(state, path)
    write_hash(path)
    res = invoke("pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", part, "--resume")
    _one_line_error(res, 2, "field 'step' is missing")


class _NotATensor:
    pass


def _vit_files(tmp_path: Path) -> dict[str, Path]:
    pickled = tmp_path / "pickled.pth"
    torch.save({"pos_embed": torch.zeros(1), "extra": _NotATensor()}, pickled)
    raw = tmp_path / "raw-pickle.pth"
    raw.write_bytes(pickle.dumps({"a": 1}))
    trunc_pth = tmp_path / "trunc.pth"
    trunc_pth.write_bytes(pickled.read_bytes()[:100])
    st = tmp_path / "full.safetensors"
    save_file({"head.weight": torch.zeros(10, 4)}, str(st))
    trunc_st = tmp_path / "trunc.safetensors"
    trunc_st.write_bytes(st.read_bytes()[:40])
    return {"pickled": pickled, "raw": raw, "trunc_pth": trunc_pth, "trunc_st": trunc_st}


def test_vit_weights_that_are_not_weights_only_or_truncated(multi_dataset, single_dataset, tmp_path):
    for name, f in _vit_files(tmp_path).items():
        res = invoke(
            "pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", tmp_path / "bb", "--vit-weights", f
        )
        _one_line_error(res, 2, f"--vit-weights {f}")
        assert "\x1b" not in res.stderr, name
        assert not (tmp_path / "bb").exists(), name  # refused before the run folder was made
    res = invoke("transfer", "--backbone", "none", "--data", single_dataset.path, "--preset", "smoke",
                 "--out", tmp_path / "g", "--vit-weights", _vit_files(tmp_path)["trunc_pth"])  # fmt: skip
    _one_line_error(res, 2, "not a readable weights-only checkpoint")
    assert not (tmp_path / "g").exists()
    res = invoke("transfer", "--backbone", "none", "--data", single_dataset.path, "--preset", "smoke",
                 "--out", tmp_path / "g", "--set", "train_episodes=99")  # fmt: skip
    assert res.exit_code == 2 and not (tmp_path / "g").exists(), res.output


def test_set_seed_negative_and_group_then_field(smoke_backbone, single_dataset, tmp_path):
    args = [*_transfer_args(smoke_backbone, single_dataset.path), "--out", tmp_path / "g"]
    _one_line_error(invoke(*args, "--set", "seed=-5"), 2, "seed")
    _one_line_error(invoke(*args, "--set", "head=3", "--set", "head.width=4"), 2, "head.width=4")
    assert not (tmp_path / "g").exists()


def test_brackets_in_an_error_are_printed(smoke_backbone, single_dataset, tmp_path):
    args = [*_transfer_args(smoke_backbone, single_dataset.path), "--out", tmp_path / "g"]
    res = invoke(*args, "--set", "near_distance=[0.03,0.01]")
    _one_line_error(res, 2, "near_distance must be [min, max]")


def test_a_full_disk_in_an_atomic_write_is_a_storage_error(tmp_path):
    target = tmp_path / "f.bin"
    with pytest.raises(StorageError, match="No space left on device") as exc:
        with atomic_path(target):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert exc.value.exit_code == 2
    assert list(tmp_path.iterdir()) == []  # the temporary is gone, nothing half-written


_LIMITED = """
import resource, signal, sys
if __name__ == "__main__":
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG, as on a full disk
    limit = int(sys.argv.pop(1))
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    from graspnerf_cli.cli import main
    sys.argv[0] = "graspnerf"
    main()
"""


def _limited(tmp_path: Path, limit: int, *args) -> subprocess.CompletedProcess:
    script = tmp_path / "limited.py"
    script.write_text(_LIMITED)
    cmd = [sys.executable, str(script), str(limit), *map(str, args)]
    return subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("workers", [1, 2])
def test_gen_scenes_on_a_full_disk(tmp_path, workers):
    store = tmp_path / "store"
    gen = ["gen-scenes", "--set", "B", "--episodes", "1", "--shard-size", "2", "--image-size", "64x80"]
    proc = _limited(tmp_path, 20_000, *gen, "--workers", workers, "--out", store)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "cannot write" in errors[0] and "shard-0000" in errors[0]
    assert not (store / "multi-B-train" / "v1").exists()
    assert not list(store.rglob("*.tmp"))


def test_pretrain_on_a_full_disk(multi_dataset, tmp_path):
    out = tmp_path / "bb"
    proc = _limited(tmp_path, 1_000_000, "pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", out)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "cannot write checkpoint" in errors[0]
    assert not (out / "manifest.json").exists() and not list(out.rglob("*.tmp"))
