"""Bad input that used to end in a traceback: one line on stderr, exit 2 (usage) or 3 (corrupt data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from grasp_fixtures import invoke
from test_report import make_eval_run

from graspnerf_cli.common.runs import RunDir
from graspnerf_cli.grasping.evaluation.eval_manifest import RESULTS_FILE
from graspnerf_cli.training.ensemble_manifest import EnsembleManifest, MemberLink


def _one_line(res, code: int, *words: str) -> None:
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output and len(res.stderr.strip().splitlines()) == 1, res.stderr
    for w in words:
        assert w in res.stderr, res.stderr


@pytest.mark.parametrize(("scenes", "words"), [("", ["names no scene"]), (",", ["names no scene"]),
                                               ("0,0", ["scene 0 more than once"]), ("1,2,1", ["more than once"])])  # fmt: skip
def test_empty_or_repeated_scene_lists_are_refused(single_dataset, tmp_path, scenes, words):
    args = ["--model", tmp_path / "none", "--data", single_dataset.path, "--preset", "smoke", "--scenes", scenes]
    _one_line(invoke("optimize", *args), 2, *words)
    _one_line(invoke("evaluate", *args, "--out", tmp_path / "e"), 2, *words)
    assert not (tmp_path / "e").exists()


@pytest.mark.parametrize("device", ["banana", "cuda:x", "cpu:0:1", "meta"])
def test_a_device_that_is_not_one_is_refused(single_dataset, smoke_grasp_model, device):
    res = invoke("optimize", "--model", smoke_grasp_model, "--data", single_dataset.path, "--preset", "smoke",
                 "--scenes", "0", "--device", device)  # fmt: skip
    _one_line(res, 2, "--device", "auto, cpu, cuda or cuda:N")


def _bad_text(path: Path, what: str) -> Path:
    if what == "folder":
        path.mkdir()
    elif what == "latin-1":
        path.write_bytes(b'{"name": "caf\xe9"}')
    else:
        path.write_text(json.dumps("a JSON string"))
    return path


@pytest.mark.parametrize("what", ["folder", "latin-1"])
def test_a_config_file_that_is_a_folder_or_not_utf8(single_dataset, tmp_path, what):
    cfg = _bad_text(tmp_path / "cfg.json", what)
    res = invoke("execute", "--data", single_dataset.path, "--scene", 0, "--grasp", 0.5, 0, 0.05, "--config", cfg)
    _one_line(res, 2, "--config", str(cfg))


@pytest.mark.parametrize("what", ["folder", "latin-1", "string"])
def test_a_run_manifest_that_is_a_folder_not_utf8_or_not_an_object(single_dataset, tmp_path, what):
    run = tmp_path / "run"
    run.mkdir()
    _bad_text(run / "manifest.json", what)
    res = invoke("optimize", "--model", run, "--data", single_dataset.path, "--preset", "smoke", "--scenes", "0")
    _one_line(res, 2, "manifest.json")


def test_an_ensemble_that_names_itself_is_refused(single_dataset, tmp_path):
    ens = RunDir(tmp_path / "ens")
    ens.path.mkdir()
    fp = "e" * 64
    me = MemberLink(path=str(ens.path), fingerprint=fp)
    ens.write_manifest(EnsembleManifest(graspnerf_version="0", fingerprint=fp, created_utc="2024-01-01T00:00:00+00:00",
                                        members=[me, me]))  # fmt: skip
    res = invoke("optimize", "--model", ens.path, "--data", single_dataset.path, "--preset", "smoke", "--scenes", "0")
    _one_line(res, 2, "is a 'grasp_ensemble' run, not a transfer run")


def test_optimize_out_an_existing_folder(single_dataset, smoke_grasp_model, tmp_path):
    res = invoke("optimize", "--model", smoke_grasp_model, "--data", single_dataset.path, "--preset", "smoke",
                 "--scenes", "0", "--out", tmp_path)  # fmt: skip
    _one_line(res, 2, "is a folder")


def test_schema_export_out_a_file(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("keep")
    _one_line(invoke("schema", "export", "--out", f), 2, "is a file, not a folder")
    assert f.read_text() == "keep"


@pytest.mark.parametrize(("size", "gib"), [("16000x16000", "17.2 GiB"), ("4096x160", "0.0439 GiB")])
def test_image_size_has_an_upper_bound_that_names_the_memory(tmp_path, size, gib):
    res = invoke("gen-scenes", "--set", "single", "--episodes", "1", "--image-size", size, "--out", tmp_path / "s")
    _one_line(res, 2, "at most 2048 a side", gib)
    assert not (tmp_path / "s" / "single-train").exists()


@pytest.mark.parametrize("distortion", [np.zeros((3, 7)).tolist(), np.zeros((2, 5)).tolist(), [0.1, 0.2], "abc"])
def test_distortion_of_the_wrong_shape_is_refused(tmp_path, single_dataset, distortion):
    from test_optimize_observation import _cam, _write_images

    from graspnerf_cli.common.errors import ValidationError
    from graspnerf_cli.grasping.search.observation import load_observation

    s = single_dataset[0]
    low, high = single_dataset.workspace
    cam = _cam(tmp_path, intrinsics=s.intrinsics, extrinsics="world_to_camera", poses=s.extrinsics,
               workspace={"low": low.tolist(), "high": high.tolist()}, distortion=distortion)  # fmt: skip
    with pytest.raises(ValidationError, match="field 'distortion'") as exc:
        load_observation([*_write_images(tmp_path, s.rgb), cam])
    assert exc.value.exit_code == 2 and "\n" not in exc.value.one_line()


@pytest.mark.parametrize("garbage", [b"not json\n", b'{"scene": "x"}\n', b"\xff\xfe\n"])
def test_garbage_results_jsonl_is_corrupt_data(tmp_path, garbage):
    run = make_eval_run(tmp_path, "r1", task="so", head="single-grasp", backbone="no-NeRF", errors=[9.0, 11.0])
    (run / RESULTS_FILE).write_bytes(garbage)
    res = invoke("report", run, "--figures", tmp_path / "figs")
    assert res.exit_code == 3 and "results.jsonl" in res.stderr and "Traceback" not in res.output, res.output
