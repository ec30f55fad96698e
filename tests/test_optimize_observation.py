"""Loading an observation that is not in a dataset: images + a camera file whose geometry is checked."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from graspnerf_cli.common.errors import UsageError, ValidationError
from graspnerf_cli.grasping.search.observation import load_observation


@pytest.fixture()
def real(single_dataset):
    """The calibration of a simulated scene: K (3,3,3), world-to-camera E (3,4,4), workspace, rgb."""
    s = single_dataset[0]
    low, high = single_dataset.workspace
    return s.intrinsics.copy(), s.extrinsics.copy(), {"low": low.tolist(), "high": high.tolist()}, s.rgb.copy()


def _write_images(tmp_path: Path, rgb: np.ndarray, names=("front.png", "left.png", "right.png")) -> list[Path]:
    paths = []
    for img, name in zip(rgb, names, strict=False):
        p = tmp_path / name
        cv2.imwrite(str(p), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        paths.append(p)
    return paths


NAMES = ("front.png", "left.png", "right.png")


def _cam(tmp_path: Path, **fields) -> Path:
    """cameras.json of ``fields``, naming the three images unless ``images`` is given (None: left out)."""
    fields.setdefault("images", list(NAMES))
    fields = {k: v for k, v in fields.items() if v is not None}
    p = tmp_path / "cameras.json"
    p.write_text(json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in fields.items()}))
    return p


def _inverse(E: np.ndarray) -> np.ndarray:
    return np.stack([np.linalg.inv(e) for e in E])


def test_world_to_camera_and_camera_to_world_give_the_same_observation(tmp_path, real) -> None:
    K, E, ws, rgb = real
    imgs = _write_images(tmp_path, rgb)
    a = load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=E, workspace=ws)])
    np.testing.assert_array_equal(a.rgb, rgb)  # PNG is lossless and channels come back as RGB
    b = load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="camera_to_world", poses=_inverse(E),
                                      workspace=ws)])  # fmt: skip
    np.testing.assert_allclose(a.extrinsics, E)
    np.testing.assert_allclose(b.extrinsics, E, atol=1e-9)


def test_the_convention_must_be_declared(tmp_path, real) -> None:
    K, E, ws, rgb = real
    imgs = _write_images(tmp_path, rgb)
    with pytest.raises(ValidationError, match="'extrinsics' is missing"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=K, poses=E, workspace=ws)])
    with pytest.raises(ValidationError, match="matrices go in 'poses'"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics=E, workspace=ws)])  # the old format
    with pytest.raises(ValidationError, match="world_to_camera"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="cam2world", poses=E, workspace=ws)])


def test_the_wrong_convention_or_order_is_caught_by_the_geometry(tmp_path, real) -> None:
    K, E, ws, rgb = real
    imgs = _write_images(tmp_path, rgb)
    # camera-to-world matrices (what ROS tf gives) declared as world-to-camera: exit 2, not a wrong grasp
    cam = _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=_inverse(E), workspace=ws)
    with pytest.raises(ValidationError, match='camera 1 does not see the workspace: .* "camera_to_world" every camera'):
        load_observation([*imgs, cam])
    # a workspace elsewhere (another frame): also not seen
    far = {"low": [2.0, 2.0, 0.0], "high": [2.4, 2.4, 0.12]}
    with pytest.raises(ValidationError, match="does not see the workspace"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=E, workspace=far)])
    # the camera file can name the images: given in another order, they are put in its order
    cam = _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=E, workspace=ws,
               images=["front.png", "left.png", "right.png"])  # fmt: skip
    obs = load_observation([imgs[2], imgs[0], imgs[1], cam])
    np.testing.assert_array_equal(obs.rgb, rgb)
    with pytest.raises(UsageError, match="names images"):
        load_observation([imgs[0], imgs[1], cam])


def test_ros_camera_info_k_and_p(tmp_path, real) -> None:
    K, E, ws, rgb = real
    imgs = _write_images(tmp_path, rgb)
    flat_k = K.reshape(3, 9)
    obs = load_observation([*imgs, _cam(tmp_path, K=flat_k, extrinsics="world_to_camera", poses=E, workspace=ws)])
    np.testing.assert_allclose(obs.intrinsics, K)
    P = np.concatenate([K, np.zeros((3, 3, 1))], axis=2).reshape(3, 12)
    obs = load_observation([*imgs, _cam(tmp_path, P=P, extrinsics="world_to_camera", poses=E, workspace=ws)])
    np.testing.assert_allclose(obs.intrinsics, K)


def test_bad_intrinsics_rotations_and_workspaces(tmp_path, real) -> None:
    K, E, ws, rgb = real
    imgs = _write_images(tmp_path, rgb)
    bad = K.copy()
    bad[0] = bad[0].T  # transposed K: not upper-triangular
    bad[0] = K[0].T
    with pytest.raises(ValidationError, match="not upper-triangular"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=bad, extrinsics="world_to_camera", poses=E, workspace=ws)])
    neg = K.copy()
    neg[1, 1, 1] = -neg[1, 1, 1]
    with pytest.raises(ValidationError, match="camera 2's focal lengths must be positive"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=neg, extrinsics="world_to_camera", poses=E, workspace=ws)])
    mirrored = E.copy()
    mirrored[2, :3, 0] *= -1  # det -1
    with pytest.raises(ValidationError, match="camera 3's rotation is not orthonormal with det"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=mirrored,
                                      workspace=ws)])  # fmt: skip
    nan = E.copy()
    nan[0, 0, 3] = np.nan
    cam = tmp_path / "nan.json"
    cam.write_text(json.dumps({"intrinsics": K.tolist(), "extrinsics": "world_to_camera", "poses": nan.tolist(),
                               "workspace": ws, "images": list(NAMES)}))  # fmt: skip
    with pytest.raises(ValidationError, match="NaN or infinite"):
        load_observation([*imgs, cam])
    mm = {"low": [300.0, -200.0, 0.0], "high": [700.0, 200.0, 120.0]}  # millimetres by mistake
    with pytest.raises(ValidationError, match="not a tabletop box"):
        load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=E, workspace=mm)])


def test_other_resolutions_are_resized_and_k_scaled(tmp_path, real) -> None:
    K, E, ws, rgb = real
    h, w = rgb.shape[1:3]
    big = np.stack([cv2.resize(im, (2 * w, 2 * h), interpolation=cv2.INTER_NEAREST) for im in rgb])
    K2 = K.copy()
    K2[:, :2, :2] *= 2
    K2[:, :2, 2] = (K[:, :2, 2] + 0.5) * 2 - 0.5  # the same camera at twice the resolution
    imgs = _write_images(tmp_path, big)
    logs: list[str] = []
    cam = _cam(tmp_path, intrinsics=K2, extrinsics="world_to_camera", poses=E, workspace=ws)
    obs = load_observation([*imgs, cam], image_size=(h, w), log=logs.append)
    assert obs.rgb.shape == rgb.shape
    np.testing.assert_allclose(obs.intrinsics, K, atol=1e-9)
    resized = [m for m in logs if "resized" in m]
    assert len(resized) == 1 and f"to the model's {w}x{h} px" in resized[0]


def test_distortion_coefficients_undistort_the_images(tmp_path, real) -> None:
    K, E, ws, rgb = real
    imgs = _write_images(tmp_path, rgb)
    zero = load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=E,
                                         workspace=ws, distortion=np.zeros((3, 5)))])  # fmt: skip
    np.testing.assert_array_equal(zero.rgb, rgb)  # zero coefficients change nothing
    d = np.tile([0.2, 0.0, 0.0, 0.0, 0.0], (3, 1))
    logs: list[str] = []
    bent = load_observation([*imgs, _cam(tmp_path, intrinsics=K, extrinsics="world_to_camera", poses=E,
                                         workspace=ws, distortion=d)], log=logs.append)  # fmt: skip
    assert not np.array_equal(bent.rgb, rgb) and "undistorted" in logs[0]


def test_npz_with_images_inside(tmp_path, real) -> None:
    K, E, ws, rgb = real
    z = tmp_path / "obs.npz"
    np.savez(z, rgb=rgb, intrinsics=K, extrinsics="camera_to_world", poses=_inverse(E),
             workspace_low=np.array(ws["low"]), workspace_high=np.array(ws["high"]))  # fmt: skip
    obs = load_observation([z])
    np.testing.assert_array_equal(obs.rgb, rgb)
    np.testing.assert_allclose(obs.extrinsics, E, atol=1e-9)


def test_bad_files(tmp_path, real) -> None:
    K, E, ws, rgb = real
    imgs = _write_images(tmp_path, rgb)
    cam = _cam(tmp_path, intrinsics=K[:2], extrinsics="world_to_camera", poses=E)
    with pytest.raises(ValidationError, match="'intrinsics' has shape"):
        load_observation([*imgs, cam])
    with pytest.raises(UsageError, match="exactly one camera file"):
        load_observation(imgs)
    with pytest.raises(UsageError, match="does not exist"):
        load_observation([tmp_path / "nope.png", cam])
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    with pytest.raises(UsageError, match="cannot read image"):
        load_observation(
            [broken, _cam(tmp_path, intrinsics=K[0], extrinsics="world_to_camera", poses=E[0], images=None)]
        )
    cam = _cam(tmp_path, intrinsics=K[0], extrinsics="world_to_camera", poses=E[0], images=None,
               workspace={"low": [0, 0, 0], "high": [0, 1, 1]})  # fmt: skip
    with pytest.raises(ValidationError, match="low < high"):
        load_observation([imgs[0], cam])
