"""The mistakes a user with real cameras makes in an observation: each one exits 2 before anything is
optimised, naming the camera, by how much, and the field of the camera file to fix.

The observations are real dataset scenes: ``examples/scene0`` (scene 0 of set B's test split at
128x160) and one written by ``datasets export-observation`` from the multi-B fixture (64x80).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from grasp_fixtures import invoke

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scene0"
NAMES = ["front.png", "left.png", "right.png"]


@pytest.fixture(params=["example", "export"])
def scene(request, tmp_path, multi_dataset) -> Path:
    """An observation folder of a real dataset scene, to spoil."""
    folder = tmp_path / "obs"
    if request.param == "example":
        shutil.copytree(EXAMPLE, folder)
    else:
        res = invoke("datasets", "export-observation", multi_dataset.path, "--scene", "0", "--out", folder)
        assert res.exit_code == 0, res.output
    return folder


def _cams(folder: Path) -> dict:
    return json.loads((folder / "cameras.json").read_text())


def _write_cams(folder: Path, doc: dict) -> None:
    (folder / "cameras.json").write_text(json.dumps(doc))


def _optimize(model: Path, *observation, extra=()):
    obs = [a for p in observation for a in ("--observation", p)]
    return invoke("optimize", "--model", model, *obs, "--preset", "smoke", "--views", "3", *extra)


def _refused(res, *needles: str) -> str:
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "Traceback" not in res.output and "\n" not in line, res.output
    for n in needles:
        assert n in line, line
    return line


def test_the_observation_as_exported_is_accepted(smoke_grasp_model, scene) -> None:
    res = _optimize(smoke_grasp_model, scene)
    assert res.exit_code == 0, res.output
    assert "the views agree" in res.stderr


def test_images_without_names_need_assume_order(smoke_grasp_model, scene) -> None:
    doc = _cams(scene)
    del doc["images"]
    _write_cams(scene, doc)
    files = [scene / n for n in NAMES]
    _refused(
        _optimize(smoke_grasp_model, *files, scene / "cameras.json"), "field 'images' is missing", "--assume-order"
    )
    res = _optimize(smoke_grasp_model, *files, scene / "cameras.json", extra=["--assume-order"])
    assert res.exit_code == 0, res.output
    # in the wrong order, --assume-order takes them as given, and the views' disagreement refuses them
    wrong = [scene / "left.png", scene / "front.png", scene / "right.png"]
    line = _refused(
        _optimize(smoke_grasp_model, *wrong, scene / "cameras.json", extra=["--assume-order"]),
        "another camera order",
        "field 'images'",
    )
    assert "['front.png', 'left.png', 'right.png']" in line


def test_images_named_in_the_wrong_order_are_refused(smoke_grasp_model, scene) -> None:
    doc = _cams(scene)
    doc["images"] = ["right.png", "left.png", "front.png"]
    _write_cams(scene, doc)
    _refused(_optimize(smoke_grasp_model, scene), "another camera order", "field 'images'")


@pytest.mark.parametrize("camera", [0, 1, 2])
def test_one_focal_length_ten_percent_short_is_refused(smoke_grasp_model, scene, camera) -> None:
    doc = _cams(scene)
    K = np.asarray(doc["intrinsics"])
    K[camera, 0, 0] *= 0.9
    K[camera, 1, 1] *= 0.9
    doc["intrinsics"] = K.tolist()
    _write_cams(scene, doc)
    line = _refused(_optimize(smoke_grasp_model, scene), f"camera {camera + 1}'s focal length looks", "'intrinsics'")
    assert "too short" in line


def _twice(scene: Path) -> None:
    for n in NAMES:
        img = cv2.imread(str(scene / n))
        cv2.imwrite(str(scene / n), cv2.resize(img, (2 * img.shape[1], 2 * img.shape[0]), cv2.INTER_LINEAR))


def test_images_twice_the_size_of_k_are_refused_unless_rescale_k(smoke_grasp_model, scene) -> None:
    h, w = cv2.imread(str(scene / "front.png")).shape[:2]
    _twice(scene)
    line = _refused(_optimize(smoke_grasp_model, scene), "'intrinsics'", "--rescale-k")
    assert f"image is {2 * w}x{2 * h} px but its K is for {w}x{h} px images" in line
    res = _optimize(smoke_grasp_model, scene, extra=["--rescale-k"])
    assert res.exit_code == 0, res.output
    assert f"K scaled from {w}x{h} to the images' {2 * w}x{2 * h} px" in res.stderr
    # the camera file may say the size K is for (ROS CameraInfo's width and height)
    doc = _cams(scene)
    doc.update(width=w, height=h)
    _write_cams(scene, doc)
    _refused(_optimize(smoke_grasp_model, scene), f"its K is for {w}x{h} px images", "--rescale-k")
    doc.update(width=[2 * w] * 3, height=[2 * h] * 3)  # K said to be for these images: its principal point is not
    _write_cams(scene, doc)
    _refused(_optimize(smoke_grasp_model, scene), "principal point", "from the centre", "'intrinsics'")


def test_k_that_cannot_belong_to_the_images(smoke_grasp_model, scene) -> None:
    doc = _cams(scene)
    K = np.asarray(doc["intrinsics"])
    mm = K.copy()
    mm[1, 0, 0] = mm[1, 1, 1] = 1.93  # a focal length in millimetres
    doc["intrinsics"] = mm.tolist()
    _write_cams(scene, doc)
    _refused(_optimize(smoke_grasp_model, scene), "camera 2's focal length fx = 1.93 px", "not millimetres")
    off = K.copy()
    off[2, 0, 2] = 3.0
    doc["intrinsics"] = off.tolist()
    _write_cams(scene, doc)
    _refused(_optimize(smoke_grasp_model, scene), "camera 3's principal point (3.0,", "'intrinsics'")


def test_extrinsics_convention_and_units_are_named(smoke_grasp_model, scene) -> None:
    doc = _cams(scene)
    E = np.asarray(doc["poses"])
    doc["poses"] = np.stack([np.linalg.inv(e) for e in E]).tolist()  # camera-to-world declared world-to-camera
    _write_cams(scene, doc)
    _refused(_optimize(smoke_grasp_model, scene), "camera 1 does not see the workspace", "extrinsics (the convention)")
    mm = E.copy()
    mm[:, :3, 3] *= 1000  # translations in millimetres
    doc["poses"] = mm.tolist()
    _write_cams(scene, doc)
    _refused(_optimize(smoke_grasp_model, scene), "does not see the workspace", "poses (units: metres)")


def test_one_focal_length_ten_percent_long_says_by_how_much(smoke_grasp_model, scene) -> None:
    doc = _cams(scene)
    K = np.asarray(doc["intrinsics"])
    K[1, 0, 0] *= 1.1
    K[1, 1, 1] *= 1.1
    doc["intrinsics"] = K.tolist()
    _write_cams(scene, doc)
    line = _refused(_optimize(smoke_grasp_model, scene), "camera 2 does not see the workspace", "intrinsics (K")
    assert "with camera 2's focal lengths" in line and "too long" in line
    assert " 0 px" not in line and " 0.0 px" not in line
