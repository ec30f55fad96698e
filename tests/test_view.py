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
    from graspnerf_cli.presets import resolve
    from graspnerf_cli.training.transfer import TransferRequest, run_transfer

    model = tmp_path / "model"
    cfg = resolve("transfer", "smoke", overrides=["epochs=1", "heldout_max_scenes=1", "candidates=64"])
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
    assert "Points3D:labels" in ents["/world/candidates/top5"]
    assert "Points3D:colors" in ents["/world/theta_slice"] and "Image:buffer" in ents["/theta_slice/image"]
    res = runner.invoke(app, ["view", "--eval", str(ev), "--scene", "0", "--save", str(rrd)])
    assert res.exit_code == 2 and "was not evaluated" in res.stderr
    from graspnerf_cli.reporting.view3d import eval_content, top_labels

    sc, content = eval_content(ev, 1, theta=True, device="cpu")
    ts = content.theta_slice
    assert ts.best.shape == (len(ts.ys), len(ts.xs)) and np.isfinite(ts.best).all()
    assert ts.image().shape == (len(ts.xs), len(ts.ys), 3) and len(ts.points()) == ts.best.size
    low, high = sc.workspace
    assert (ts.points() >= low - 1e-9).all() and (ts.points() <= high + 1e-9).all()
    last = content.trajectory.shape[0] - 1
    labels = top_labels(5, content.trajectory_scores[last], content.trajectory_errors[last])
    from graspnerf_cli.grasping.evaluation.eval_results import read_results

    final = read_results(ev)[0].records["4"]  # the last recorded step holds the final top five
    assert labels[0] == f"top1: Θ {final.scores[0]:.2f}, {final.errors_mm[0]:.1f} mm"
    np.testing.assert_allclose(content.trajectory_errors[last], final.errors_mm, atol=0.05)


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
    want = {"/description", "/world/workspace", "/world/top_faces", "/world/spawned", "/world/attempts/current",
            "/world/attempts/current/approach", "/world/attempts/history",
            *(f"/world/cameras/{c}{s}" for c in ("front", "left", "right") for s in ("", "/image"))}  # fmt: skip
    assert want <= set(ents), want - set(ents)
    from graspnerf_cli.reporting.view3d import declutter_content

    dc = declutter_content(run, 0)
    assert not dc.differences  # the replay follows the record
    assert len(dc.images_before) == len(dc.attempts) and dc.images_before[0].shape == (3, 64, 80, 3)
    on_table = [len(f) for f in dc.faces_before] + [len(dc.final_faces)]
    for k, a in enumerate(dc.attempts):  # a lifted object's faces are gone at the next attempt
        assert (on_table[k + 1] < on_table[k]) == (a.outcome.success or bool(a.lost))
    assert on_table[-1] < on_table[0]
    assert not np.array_equal(dc.images_before[0], dc.images_before[-1])  # the cameras see the change
    res = runner.invoke(app, ["view", "--declutter", str(run), "--episode", "3", "--save", str(rrd)])
    assert res.exit_code == 2 and "outside the run's 0..0" in res.stderr


def test_spawn_without_a_display_exits_2_and_names_save(single_dataset, monkeypatch, tmp_path) -> None:
    pytest.importorskip("rerun")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["view", "--data", str(single_dataset.path), "--scene", "0", "--spawn"])
    assert res.exit_code == 2 and "--save" in res.stderr and "display" in res.stderr
    assert not list(tmp_path.iterdir())


def test_png_alone_writes_no_rrd(single_dataset, monkeypatch, tmp_path) -> None:
    pytest.importorskip("rerun")
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["view", "--data", str(single_dataset.path), "--scene", "0", "--png", "v.png"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.png"]
    assert res.stdout.strip().splitlines()[-1] == "v.png"
