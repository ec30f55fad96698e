"""`graspnerf view`: rerun recordings of a dataset scene and of an eval run, read back with rerun's CLI."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.reporting.view3d import fuse_point_cloud

runner = CliRunner()
SCENE_ENTITIES = {
    "/description",
    "/world",
    "/world/workspace",
    "/world/points",
    "/world/top_faces",
    "/world/top_faces/mesh",
    "/world/grasp/demonstrated",
    "/world/grasp/demonstrated/approach",
    *(f"/world/cameras/{c}{s}" for c in ("front", "left", "right") for s in ("", "/image", "/depth")),
}


def _rrd_entities(path: Path) -> dict[str, set[str]]:
    """Entity path -> its component columns, as `rerun rrd print` lists them."""
    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
    out = subprocess.run([*cmd, "rrd", "print", str(path)], capture_output=True, text=True, check=True).stdout
    found: dict[str, set[str]] = {}
    for m in re.finditer(r"^Chunk\(.*?\) with \d+ rows .*? - (\S+) - data columns: \[(.*)\]$", out, re.M):
        found.setdefault(m.group(1), set()).update(m.group(2).split())
    return found


def test_without_rerun_it_says_how_to_install(monkeypatch, single_dataset) -> None:
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    res = runner.invoke(app, ["view", "--data", str(single_dataset.path), "--scene", "0"])
    assert res.exit_code == 2
    assert "pip install -e '.[viz]'" in res.stderr


def test_data_or_eval_exactly_once(single_dataset) -> None:
    res = runner.invoke(app, ["view", "--scene", "0"])
    assert res.exit_code == 2 and "exactly one of --data, --eval or --declutter" in res.stderr


def test_fused_points_of_top_faces_lie_at_the_object_heights(single_dataset) -> None:
    s = single_dataset[0]
    ws = single_dataset.workspace
    h = float(s.obj_height[s.grasp_object])
    for cam in range(3):
        mask = s.valid_mask[cam]
        depth = np.where(mask, s.depth[cam], np.nan)  # only the top-face pixels
        pts, cols = fuse_point_cloud(s.rgb[cam : cam + 1], depth[None], s.intrinsics[cam : cam + 1],
                                     s.extrinsics[cam : cam + 1], (ws.low, ws.high))  # fmt: skip
        assert len(pts) == mask.sum() > 0 and cols.dtype == np.uint8
        np.testing.assert_allclose(pts[:, 2], h, atol=2e-3)  # a top face is flat at the object's height


def test_view_data_writes_a_recording_rerun_can_read(single_dataset, tmp_path) -> None:
    pytest.importorskip("rerun")
    rrd = tmp_path / "scene.rrd"
    res = runner.invoke(app, ["view", "--data", str(single_dataset.path), "--scene", "0", "--save", str(rrd)])
    assert res.exit_code == 0, res.output
    assert res.stdout.strip().splitlines()[-1] == str(rrd)  # the last stdout line is the path written
    ents = _rrd_entities(rrd)
    assert SCENE_ENTITIES <= set(ents), SCENE_ENTITIES - set(ents)
    assert {"Pinhole:image_from_camera", "Transform3D:translation"} <= ents["/world/cameras/front"]
    assert "Points3D:colors" in ents["/world/points"]
    assert not (tmp_path / "scene.rrd.tmp").exists()
    res = runner.invoke(app, ["view", "--data", str(single_dataset.path), "--scene", "99", "--save", str(rrd)])
    assert res.exit_code == 2 and "out of range" in res.stderr


def test_view_eval_adds_candidates_and_trajectories(single_dataset, tmp_path) -> None:
    pytest.importorskip("rerun")
    from graspnerf_cli.training.transfer import TransferRequest, run_transfer
    from graspnerf_cli.training.transfer_config import resolve_transfer_config

    model = tmp_path / "model"
    cfg = resolve_transfer_config("smoke", ["epochs=1", "heldout_max_scenes=1", "candidates=64"])
    run_transfer(TransferRequest(data=str(single_dataset.path), backbone=None, config=cfg, out=model, device="cpu",
                                 plain=True))  # fmt: skip
    ev = tmp_path / "eval"
    res = runner.invoke(app, ["evaluate", "--model", str(model), "--data", str(single_dataset.path), "--out", str(ev),
                              "--scenes", "1", "--preset", "smoke", "--candidates", "64", "--steps", "4",
                              "--record", "2,4", "--device", "cpu", "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    rrd = tmp_path / "eval.rrd"
    res = runner.invoke(app, ["view", "--eval", str(ev), "--scene", "1", "--save", str(rrd), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["rrd"] == str(rrd)
    ents = _rrd_entities(rrd)
    want = SCENE_ENTITIES | {"/world/candidates/initial", "/world/candidates/top5"}
    want |= {f"/world/trajectories/top{k}" for k in range(1, 6)} | {f"/theta/top{k}" for k in range(1, 6)}
    assert want <= set(ents), want - set(ents)
    assert "Points3D:colors" in ents["/world/candidates/initial"]  # coloured by Θ
    res = runner.invoke(app, ["view", "--eval", str(ev), "--scene", "0", "--save", str(rrd)])
    assert res.exit_code == 2 and "was not evaluated" in res.stderr


def test_view_declutter_plays_an_episode_on_the_attempt_timeline(tmp_path) -> None:
    pytest.importorskip("rerun")
    run = tmp_path / "oracle"
    res = runner.invoke(app, ["declutter", "--method", "oracle", "--set", "B", "--episodes", "1",
                              "--image-size", "64x80", "--out", str(run), "--json"])  # fmt: skip
    assert res.exit_code == 0, res.output
    rrd = tmp_path / "episode.rrd"
    res = runner.invoke(app, ["view", "--declutter", str(run), "--episode", "0", "--save", str(rrd)])
    assert res.exit_code == 0, res.output
    assert res.stdout.strip().splitlines()[-1] == str(rrd)
    ents = _rrd_entities(rrd)
    want = {"/description", "/world/workspace", "/world/top_faces", "/world/attempts/current",
            "/world/attempts/current/approach", "/world/attempts/history"}  # fmt: skip
    assert want <= set(ents), want - set(ents)
    res = runner.invoke(app, ["view", "--declutter", str(run), "--episode", "3", "--save", str(rrd)])
    assert res.exit_code == 2 and "outside the run's 0..0" in res.stderr
