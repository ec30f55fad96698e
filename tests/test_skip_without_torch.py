"""A stage that finds its work done decides so without importing torch, timm or pybullet: the skip reads
manifests and dataset fingerprints only. Each command runs in a fresh interpreter, as from a shell."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from grasp_fixtures import invoke, smoke_transfer_args

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "timm", "pybullet", "torchvision")

# Runs the CLI as `graspnerf ARGS...` would, then says which heavy modules it had imported.
_PROBE = """
import json, sys
from graspnerf_cli.cli import main
heavy = sys.argv[2]
sys.argv = ["graspnerf", *json.loads(sys.argv[1])]
code = 0
try:
    main()
except SystemExit as exc:
    code = exc.code or 0
print("LOADED " + json.dumps([code, [m for m in json.loads(heavy) if m in sys.modules]]))
"""


def _fresh_process(*args) -> tuple[int, list[str], str]:
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps([str(a) for a in args]), json.dumps(HEAVY)],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    line = next((x for x in proc.stdout.splitlines() if x.startswith("LOADED ")), None)
    assert line is not None, proc.stdout + proc.stderr
    code, loaded = json.loads(line[len("LOADED ") :])
    return code, loaded, proc.stdout + proc.stderr


def test_pretrain_transfer_and_evaluate_skip_without_torch(
    tmp_path: Path, smoke_backbone: Path, smoke_grasp_model: Path, single_dataset, multi_dataset
) -> None:
    eval_out = tmp_path / "eval"
    evaluate = [
        "evaluate", "--model", smoke_grasp_model, "--data", single_dataset.path, "--views", "1",
        "--preset", "smoke", "--scenes", "0", "--device", "cpu", "--out", eval_out,
    ]  # fmt: skip
    assert invoke(*evaluate).exit_code == 0
    commands = {
        "pretrain": ["pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", smoke_backbone],
        "transfer": smoke_transfer_args(smoke_backbone, single_dataset.path, smoke_grasp_model),
        "evaluate": evaluate,
    }
    for args in commands.values():
        _assert_skips_light(*args, *(["--device", "cpu"] if args[0] != "evaluate" else []))


def test_train_baseline_skips_without_torch(tmp_path: Path, multi_dataset) -> None:
    args = [
        "train-baseline", "transporter", "--data", multi_dataset.path, "--preset", "smoke", "--set", "steps=2",
        "--out", tmp_path / "tp", "--device", "cpu",
    ]  # fmt: skip
    assert invoke(*args).exit_code == 0
    _assert_skips_light(*args)


def test_declutter_skips_without_torch_or_pybullet(tmp_path: Path, smoke_grasp_model: Path) -> None:
    args = [
        "declutter", "--model", smoke_grasp_model, "--set", "single", "--episodes", "1", "--method", "random",
        "--image-size", "64x80", "--preset", "smoke", "--out", tmp_path / "d", "--device", "cpu",
    ]  # fmt: skip
    assert invoke(*args).exit_code == 0
    _assert_skips_light(*args)


def test_optimize_skips_without_torch(tmp_path: Path, smoke_grasp_model: Path, single_dataset) -> None:
    args = [
        "optimize", "--model", smoke_grasp_model, "--data", single_dataset.path, "--scenes", "0", "--views", "1",
        "--preset", "smoke", "--out", tmp_path / "grasps.json", "--device", "cpu",
    ]  # fmt: skip
    assert invoke(*args).exit_code == 0
    _assert_skips_light(*args)


def _assert_skips_light(*args) -> None:
    """``graspnerf ARGS`` in a fresh process finds its run done and imports no heavy module."""
    code, loaded, output = _fresh_process(*args)
    assert code == 0, output
    assert "skip" in output, f"{args[0]} did not skip:\n{output}"
    assert loaded == [], f"{args[0]} found its run done but imported {loaded}"


def test_a_stage_with_work_still_imports_torch(tmp_path: Path, smoke_grasp_model: Path, single_dataset) -> None:
    """The probe can fail: evaluating a new run loads the model, and with it torch."""
    code, loaded, output = _fresh_process(
        "evaluate", "--model", smoke_grasp_model, "--data", single_dataset.path, "--views", "1",
        "--preset", "smoke", "--scenes", "1", "--device", "cpu", "--out", tmp_path / "eval",
    )  # fmt: skip
    assert code == 0, output
    assert "torch" in loaded
