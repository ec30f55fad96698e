"""The Transporter-style pick baseline: train-baseline, inference, evaluate/report through --model."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from grasp_fixtures import invoke, json_out

from graspnerf_cli.baselines.heightmap import Grid, scene_heightmap
from graspnerf_cli.baselines.transporter import label_cell, peaks, se2_augment
from graspnerf_cli.common.atomic import sha256_file
from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.grasping.evaluation.eval_manifest import EvalManifest
from graspnerf_cli.grasping.evaluation.eval_results import read_results
from graspnerf_cli.inference.load import load_grasp_model
from graspnerf_cli.presets import resolve


@pytest.fixture(scope="module")
def pick_run(tmp_path_factory, multi_dataset) -> Path:
    out = tmp_path_factory.mktemp("pick") / "tp-smoke"
    res = invoke(
        "train-baseline", "transporter", "--data", multi_dataset.path, "--preset", "smoke", "--out", out, "--json"
    )
    assert res.exit_code == 0, res.output
    assert json_out(res)["status"] == "trained"
    return out


def test_train_writes_a_pick_model_run_and_skips_an_identical_rerun(pick_run, multi_dataset):
    m = RunDir(pick_run).read_manifest_json()
    assert m["kind"] == "pick_model" and m["baseline"] == "transporter"
    assert m["dataset"]["fingerprint"] == multi_dataset.fingerprint and m["demos"] == len(multi_dataset)
    assert m["config"]["preset"] == "smoke" and m["heightmap_shape"] == [128, 128] and m["wall_time_s"] > 0
    assert (pick_run / "weights.safetensors").is_file()
    res = invoke(
        "train-baseline", "transporter", "--data", multi_dataset.path, "--preset", "smoke", "--out", pick_run, "--json"
    )
    assert res.exit_code == 0 and json_out(res)["status"] == "skipped"


def test_inference_gives_distinct_peaks_on_the_heightmap(pick_run, single_dataset):
    model, manifest = load_grasp_model(pick_run)  # the same loader evaluate uses dispatches on the kind
    scene = single_dataset[0]
    hm = model.heightmap(scene.rgb, scene.depth, scene.intrinsics, scene.extrinsics)
    pos, scores = model.predict(hm, 5)
    assert pos.shape == (5, 3) and np.all(np.diff(scores) <= 0)
    scores_map = model.logits(hm)
    r, c = np.unravel_index(int(np.argmax(scores_map)), scores_map.shape)
    assert np.allclose(pos[0], hm.points()[r, c])  # the argmax cell, at the heightmap's height
    cells = model.grid.world_to_cell(pos)
    assert np.allclose(pos[:, 2], hm.height[cells[:, 0], cells[:, 1]])
    xy = pos[:, :2]
    d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    assert d[np.triu_indices(5, 1)].min() >= 0.01  # NMS: at least 1 cm apart


def test_peaks_suppress_neighbours():
    grid = Grid.over(((0.0, 0.0, 0.0), (0.2, 0.2, 0.1)), 0.002)
    pts = np.concatenate([grid.centres(), np.zeros((*grid.shape, 1))], axis=-1)
    scores = np.zeros(grid.shape)
    scores[50, 50], scores[50, 52], scores[80, 20] = 3.0, 2.0, 1.0  # 4 mm and far away
    idx = peaks(scores, pts, 2, 0.01)
    assert [divmod(int(i), grid.shape[1]) for i in idx] == [(50, 50), (80, 20)]


def test_se2_augmentation_moves_the_label_with_the_map(multi_dataset):
    cfg = resolve("train-baseline", "cpu")
    grid = Grid.over(multi_dataset.workspace, cfg.pixel_mm / 1000)
    scene = multi_dataset[0]
    hm = scene_heightmap(scene, grid)
    label = label_cell(grid, scene.grasp_x)
    height = hm.height.copy()
    r0, c0 = label
    height[r0 - 1 : r0 + 2, c0 - 1 : c0 + 2] = 0.5  # a 3x3 marker no other cell has, centred on the label
    rng = np.random.default_rng(3)
    moved = 0
    for _ in range(10):
        color, h, (r, c) = se2_augment(hm.color, height, label, cfg, rng)
        assert color.shape == hm.color.shape and h.shape == height.shape
        assert h[r, c] == pytest.approx(0.5, abs=1e-6)
        moved += (r, c) != label
    assert moved >= 8


def test_evaluate_and_report_accept_the_pick_model(pick_run, single_dataset, tmp_path):
    out = tmp_path / "eval"
    res = invoke("evaluate", "--model", pick_run, "--data", single_dataset.path, "--preset", "smoke",
                 "--scenes", "0,1", "--out", out)  # fmt: skip
    assert res.exit_code == 0, res.output
    m = RunDir(out).load_manifest(EvalManifest)
    assert m.model.head == "Transporter (RGB-D)" and m.model.backbone == "multi-grasp"
    results = read_results(out)
    assert len(results) == 2
    for r in results:
        recs = [r.records[str(s)] for s in m.config.record]
        assert all(rec.positions == recs[0].positions for rec in recs)  # the same top five at every step
        assert len(recs[0].positions) == 5 and np.isfinite(r.random_candidate_mm)
    rep = invoke("report", out, "--format", "markdown")
    assert rep.exit_code == 0, rep.output
    assert "Transporter (RGB-D) multi-grasp" in rep.stdout
    # views must match what the model fuses
    res = invoke("evaluate", "--model", pick_run, "--data", single_dataset.path, "--preset", "smoke",
                 "--views", "1", "--scenes", "0", "--out", tmp_path / "e1")  # fmt: skip
    assert res.exit_code == 2 and "fuses 3 cameras" in res.stderr
    assert not (tmp_path / "e1").exists()  # refused before the run folder was made
    # a search method has no Θ to search here: refused, not run as its own ranking under another name
    res = invoke("evaluate", "--model", pick_run, "--data", single_dataset.path, "--preset", "smoke",
                 "--method", "cem", "--scenes", "0", "--out", tmp_path / "cem")  # fmt: skip
    assert res.exit_code == 2 and "no Θ to search" in res.stderr and not (tmp_path / "cem").exists()


def test_resume_reaches_the_same_weights(single_dataset, tmp_path):
    args = ["train-baseline", "transporter", "--data", single_dataset.path, "--preset", "smoke", "--set", "steps=4"]
    full, part = tmp_path / "full", tmp_path / "part"
    assert invoke(*args, "--out", full).exit_code == 0
    assert invoke(*args, "--out", part).exit_code == 0
    run = RunDir(part)
    run.manifest_path.unlink()
    run.weights_path.unlink()
    run.checkpoint_paths()[-1].unlink()  # interrupted after step 2
    res = invoke(*args, "--out", part)
    assert res.exit_code == 2 and "unfinished" in res.stderr
    res = invoke(*args, "--out", part, "--resume")
    assert res.exit_code == 0, res.output
    a, b = RunDir(full).load_weights(), run.load_weights()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_bad_input_exits_2(single_dataset, smoke_grasp_model, tmp_path):
    base = ["train-baseline", "transporter", "--preset", "smoke"]
    nodepth = tmp_path / "nodepth" / "v1"
    shutil.copytree(single_dataset.path, nodepth)
    for shard in nodepth.glob("shard-*.h5"):
        with h5py.File(shard, "r+") as f:
            f["depth"][...] = 0
    manifest = json.loads((nodepth / "manifest.json").read_text())  # hashes match: only the depth is missing
    for entry in manifest["shards"]:
        shard = nodepth / entry["file"]
        entry.update(sha256=sha256_file(shard), bytes=shard.stat().st_size)
    manifest["totals"]["bytes"] = sum(e["bytes"] for e in manifest["shards"])
    (nodepth / "manifest.json").write_text(json.dumps(manifest))
    res = invoke(*base, "--data", nodepth, "--out", tmp_path / "a")
    assert res.exit_code == 2 and "no depth" in res.stderr and res.stderr.startswith("error:")
    res = invoke(*base, "--data", single_dataset.path, "--set", "pixel_mm=13", "--out", tmp_path / "b")
    assert res.exit_code == 2 and "at least 32" in res.stderr
    res = invoke(*base, "--data", single_dataset.path, "--resume", "--out", smoke_grasp_model)
    assert res.exit_code == 2 and "'grasp_model' run, not a 'pick_model' one" in res.stderr
    assert json.loads((smoke_grasp_model / "manifest.json").read_text())["kind"] == "grasp_model"  # untouched
    res = invoke(*base, "--data", single_dataset.path, "--demos", "0", "--out", tmp_path / "c")
    assert res.exit_code == 2 and "--demos" in res.stderr
    assert "Traceback" not in res.output


def test_declutter_runs_the_pick_model_on_rendered_depth(pick_run, tmp_path):
    from graspnerf_cli.grasping.evaluation.declutter import read_attempts

    out = tmp_path / "decl"
    res = invoke("declutter", "--model", pick_run, "--set", "single", "--episodes", 1, "--image-size", "64x80",
                 "--preset", "smoke", "--out", out, "--json")  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["model"]["head"] == "Transporter (RGB-D)"
    attempts = read_attempts(out)
    assert 1 <= len(attempts) <= 2 and doc["summary"]["attempts"] == len(attempts)
    res = invoke("declutter", "--model", pick_run, "--set", "single", "--episodes", 1, "--image-size", "64x80",
                 "--method", "random", "--preset", "smoke", "--out", tmp_path / "random")  # fmt: skip
    assert res.exit_code == 2 and "no Θ to search" in res.stderr and not (tmp_path / "random").exists()
    # The report names the method it ran, not the --method default the pick model ignores.
    from graspnerf_cli.reporting.declutter import rows, split_runs

    assert doc["method"] == "gradient" and [r["method"] for r in rows(split_runs([out])[1])] == ["transporter"]


def test_runs_list_shows_the_pick_run(pick_run):
    res = invoke("runs", "list", "--dir", pick_run.parent, "--json")
    assert res.exit_code == 0, res.output
    rows = [r for r in json.loads(res.stdout) if r["path"] == str(pick_run)]
    assert rows and rows[0]["kind"] == "pick" and "demos" in rows[0]["lineage"]


def test_an_observation_without_depth_is_refused(pick_run, single_dataset):
    from graspnerf_cli.common.errors import UsageError
    from graspnerf_cli.grasping.search.config import OptimizeConfig
    from graspnerf_cli.grasping.search.predict import optimize_observation

    model, _ = load_grasp_model(pick_run)
    s = single_dataset[0]
    cfg = OptimizeConfig(candidates=16)
    with pytest.raises(UsageError, match="needs depth"):
        optimize_observation(model, s.rgb, s.intrinsics, s.extrinsics, single_dataset.workspace, cfg, seed=0)
    res = optimize_observation(model, s.rgb, s.intrinsics, s.extrinsics, single_dataset.workspace, cfg, seed=0,
                               depth=s.depth)  # fmt: skip
    assert res.method == "transporter" and sorted(res.records) == list(cfg.record)
