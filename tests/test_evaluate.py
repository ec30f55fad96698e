"""evaluate / optimize end to end with a real (smoke-preset) grasp model on the fixture datasets."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.atomic import sha256_file
from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.grasping.evaluation.eval_manifest import EvalManifest
from graspnerf_cli.grasping.evaluation.eval_results import read_results
from graspnerf_cli.grasping.evaluation.metrics import MM, scene_faces, scene_quads, seals, translation_error
from graspnerf_cli.sim.gripper import GripperConfig

runner = CliRunner()
FAST = ["--preset", "smoke", "--candidates", "64", "--steps", "4", "--record", "2,4", "--device", "cpu"]


@pytest.fixture(scope="module")
def grasp_run(single_dataset, tmp_path_factory) -> Path:
    """A no-NeRF grasp model (Ω, Φ, Ψ trained jointly for one smoke epoch) on `single-train`."""
    from graspnerf_cli.presets import resolve
    from graspnerf_cli.training.transfer import TransferRequest, run_transfer

    out = tmp_path_factory.mktemp("grasp") / "model"
    cfg = resolve("transfer", "smoke", overrides=["epochs=1", "heldout_max_scenes=1", "candidates=64"])
    run_transfer(TransferRequest(data=str(single_dataset.path), backbone=None, config=cfg, out=out, device="cpu",
                                 plain=True))  # fmt: skip
    return out


def _evaluate(grasp_run, ds_path, out, *extra) -> object:
    return runner.invoke(app, ["evaluate", "--model", str(grasp_run), "--data", str(ds_path), "--out", str(out),
                               "--scenes", "0,2", *FAST, *extra])  # fmt: skip


def test_evaluate_writes_an_eval_run_and_skips_a_rerun(grasp_run, single_dataset, tmp_path) -> None:
    out = tmp_path / "eval"
    res = _evaluate(grasp_run, single_dataset.path, out)
    assert res.exit_code == 0, res.output
    assert res.stdout.strip().splitlines()[-1] == str(out)  # the last line on stdout is the eval run folder
    m: EvalManifest = RunDir(out).load_manifest(EvalManifest)  # type: ignore[assignment]
    assert m.kind == "eval" and m.task_label == "so" and m.scenes == [0, 2] and m.method == "gradient"
    assert (m.model.backbone, m.model.head) == ("no-NeRF", "single-grasp")  # from the manifests
    assert m.dataset.fingerprint == single_dataset.fingerprint and m.views == 3
    assert [s.step for s in m.summary.steps] == [2, 4]
    assert m.summary.theta_evaluations_per_scene == 64 * 5
    results = read_results(out)
    assert [r.scene for r in results] == [0, 2]
    for r in results:  # the stored errors are the metric applied to the stored positions
        quads = scene_quads(single_dataset[r.scene])
        rec = r.records["4"]
        np.testing.assert_allclose(rec.errors_mm, translation_error(np.array(rec.positions), quads) * MM, rtol=1e-9)
        assert rec.best_success_mm == rec.errors_mm[0] and rec.lowest_from_5_mm == min(rec.errors_mm)
        g = GripperConfig()  # and the seals are the seal metric with execute's cup
        faces = scene_faces(single_dataset[r.scene])
        assert rec.seals == seals(np.array(rec.positions), faces, g.cup_radius, (g.overshoot, g.pregrasp)).tolist()
        assert np.array(r.trajectory).shape == (5, 5, 3)
    mean = np.mean([r.records["4"].best_success_mm for r in results])
    assert m.summary.steps[1].best_success.mean_mm == pytest.approx(mean)
    assert m.summary.steps[1].seal_rate == np.mean([r.records["4"].seals[0] for r in results])
    assert m.summary.seal_radius_mm == pytest.approx(g.cup_radius * 1000)
    again = _evaluate(grasp_run, single_dataset.path, out)
    assert again.exit_code == 0 and "skipped" in again.output
    assert again.stdout.strip().splitlines()[-1] == str(out)
    doc = json.loads(_evaluate(grasp_run, single_dataset.path, out, "--json").stdout)
    assert doc["run"] == str(out) and doc["status"] == "skipped"
    forced = _evaluate(grasp_run, single_dataset.path, out, "--force")
    assert forced.exit_code == 0 and "skipped" not in forced.output
    other = _evaluate(grasp_run, single_dataset.path, out, "--views", "1")
    assert other.exit_code == 2 and "different config" in other.output
    # The report reads it: a Table 1 row 'so' with a value in the single-grasp / no-NeRF column.
    rep = runner.invoke(app, ["report", str(out), "--format", "csv", "--step", "4"])
    assert rep.exit_code == 0, rep.output
    row = next(line for line in rep.stdout.splitlines() if ",best-success,so," in line).split(",")
    assert float(row[5]) == pytest.approx(m.summary.steps[1].best_success.mean_mm, abs=0.01)


@pytest.mark.parametrize("method", ["random", "cem"])
def test_baselines_go_through_the_same_metric(grasp_run, single_dataset, tmp_path, method) -> None:
    out = tmp_path / method
    res = _evaluate(grasp_run, single_dataset.path, out, "--method", method, "--views", "1")
    assert res.exit_code == 0, res.output
    m = RunDir(out).load_manifest(EvalManifest)
    expected = 64 if method == "random" else 64 * 5
    assert m.method == method and m.summary.theta_evaluations_per_scene == expected


def test_optimize_on_scenes_json_and_hdf5(grasp_run, single_dataset, tmp_path) -> None:
    args = ["optimize", "--model", str(grasp_run), "--data", str(single_dataset.path), "--scenes", "1", *FAST]
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["frame"] == "world" and doc["scenes"][0]["scene"] == 1
    best = doc["scenes"][0]["best"]
    low, high = single_dataset.workspace
    assert np.all(np.array(best["x"]) >= low - 1e-6) and np.all(np.array(best["x"]) <= high + 1e-6)
    assert best["d"] == [0.0, 0.0, -1.0] and len(doc["scenes"][0]["records"]["2"]) == 5
    h5 = tmp_path / "grasps.h5"
    res = runner.invoke(app, [*args, "--out", str(h5)])
    assert res.exit_code == 0, res.output
    with h5py.File(h5) as f:
        assert f["positions"].shape == (1, 2, 5, 3)
        np.testing.assert_allclose(f["positions"][0, 1, 0], best["x"], atol=1e-6)  # same seed, same result
    res = runner.invoke(app, [*args, "--out", str(h5)])
    assert res.exit_code == 0 and "skipped" in res.output


def test_optimize_on_an_observation_from_files(grasp_run, single_dataset, tmp_path) -> None:
    scene = single_dataset[0]
    images = []
    for i in range(3):
        p = tmp_path / f"cam{i}.png"
        cv2.imwrite(str(p), cv2.cvtColor(scene.rgb[i], cv2.COLOR_RGB2BGR))
        images.append(p)
    low, high = single_dataset.workspace
    cam = tmp_path / "cameras.json"
    cam.write_text(json.dumps({"intrinsics": scene.intrinsics.tolist(), "extrinsics": "world_to_camera",
                               "poses": scene.extrinsics.tolist(), "images": [p.name for p in images],
                               "workspace": {"low": low.tolist(), "high": high.tolist()}}))  # fmt: skip
    obs = [a for p in [*images, cam] for a in ("--observation", str(p))]
    base = ["optimize", "--model", str(grasp_run), *obs, *FAST, "--seed", "0"]
    res = runner.invoke(app, [*base, "--json"])
    assert res.exit_code == 0, res.output
    from_files = json.loads(res.stdout)["scenes"][0]
    assert from_files["scene"] is None
    # The same pixels and calibration as dataset scene 0 give the same grasps (seed 0 + scene 0).
    res = runner.invoke(app, ["optimize", "--model", str(grasp_run), "--data", str(single_dataset.path),
                              "--scenes", "0", *FAST, "--json"])  # fmt: skip
    from_data = json.loads(res.stdout)["scenes"][0]
    np.testing.assert_allclose(from_files["best"]["x"], from_data["best"]["x"], atol=1e-5)
    one = ["--observation", str(images[0]), "--observation", str(tmp_path / "one.json")]
    (tmp_path / "one.json").write_text(json.dumps({"intrinsics": scene.intrinsics[0].tolist(),
                                                   "extrinsics": "world_to_camera",
                                                   "poses": scene.extrinsics[0].tolist(),
                                                   "workspace": {"low": low.tolist(), "high": high.tolist()}}))  # fmt: skip
    res = runner.invoke(app, ["optimize", "--model", str(grasp_run), *one, *FAST, "--views", "3"])
    assert res.exit_code == 2 and "--views 3 needs 3 cameras" in res.output
    res = runner.invoke(app, ["optimize", "--model", str(grasp_run), *one, *FAST, "--views", "1", "--json"])
    assert res.exit_code == 0, res.output


def test_bad_inputs(grasp_run, single_dataset, tmp_path) -> None:
    res = _evaluate(grasp_run, single_dataset.path, tmp_path / "e", "--candidates", "0")
    assert res.exit_code == 2 and "--candidates" in res.output
    res = _evaluate(grasp_run, single_dataset.path, tmp_path / "e", "--views", "2")
    assert res.exit_code == 2 and "--views 2" in res.output
    res = runner.invoke(app, ["optimize", "--model", str(grasp_run), *FAST])
    assert res.exit_code == 2 and "either --data or --observation" in res.output
    # Broken lineage: the model names a backbone run that is missing, then one whose fingerprint differs.
    broken = tmp_path / "broken"
    shutil.copytree(grasp_run, broken)
    manifest = json.loads((broken / "manifest.json").read_text())
    manifest.update(backbone_mode="frozen", backbone={"path": str(tmp_path / "gone"), "fingerprint": "a" * 64})
    (broken / "manifest.json").write_text(json.dumps(manifest))
    res = _evaluate(broken, single_dataset.path, tmp_path / "e")
    assert res.exit_code == 2 and "is missing" in res.output and "gone" in res.output
    (tmp_path / "gone").mkdir()
    (tmp_path / "gone" / "manifest.json").write_text(json.dumps({"kind": "backbone", "fingerprint": "b" * 64}))
    res = _evaluate(broken, single_dataset.path, tmp_path / "e")
    assert res.exit_code == 2 and "changed since" in res.output


def test_dataset_without_top_faces_is_refused(grasp_run, single_dataset, tmp_path) -> None:
    """A consistent dataset (hashes updated) whose scenes carry no top-face labels."""
    copy = tmp_path / "unlabelled" / "v1"
    shutil.copytree(single_dataset.path, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    for shard in manifest["shards"]:
        path = copy / shard["file"]
        with h5py.File(path, "r+") as f:
            f["top_face_count"][...] = 0
        shard["sha256"], shard["bytes"] = sha256_file(path), path.stat().st_size
    manifest["totals"]["bytes"] = sum(s["bytes"] for s in manifest["shards"])
    (copy / "manifest.json").write_text(json.dumps(manifest))
    res = _evaluate(grasp_run, copy, tmp_path / "e")
    assert res.exit_code == 2 and "no ground-truth top faces" in res.output, res.output
