"""Loading an observation that is not in a dataset: PNG/JPG images + K/extrinsics as JSON or npz."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from graspnerf_cli.common.errors import UsageError, ValidationError
from graspnerf_cli.grasping.observation import load_observation

K = np.array([[100.0, 0, 39.5], [0, 100.0, 31.5], [0, 0, 1]])
E = np.eye(4)
E[2, 3] = 1.0


def _images(tmp_path: Path, n: int = 3) -> tuple[list[Path], np.ndarray]:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(n, 64, 80, 3), dtype=np.uint8)
    paths = []
    for i in range(n):
        p = tmp_path / f"cam{i}.png"
        cv2.imwrite(str(p), cv2.cvtColor(rgb[i], cv2.COLOR_RGB2BGR))
        paths.append(p)
    return paths, rgb


def test_png_plus_json(tmp_path: Path) -> None:
    paths, rgb = _images(tmp_path)
    cam = tmp_path / "cameras.json"
    cam.write_text(json.dumps({"intrinsics": [K.tolist()] * 3, "extrinsics": [E.tolist()] * 3,
                               "workspace": {"low": [0.3, -0.2, 0.0], "high": [0.7, 0.2, 0.12]}}))  # fmt: skip
    obs = load_observation([*paths, cam])
    assert obs.views == 3
    np.testing.assert_array_equal(obs.rgb, rgb)  # PNG is lossless and channels come back as RGB
    np.testing.assert_allclose(obs.intrinsics[1], K)
    np.testing.assert_allclose(obs.workspace[1], [0.7, 0.2, 0.12])


def test_one_jpg_with_unbatched_camera(tmp_path: Path) -> None:
    rgb = np.zeros((64, 80, 3), np.uint8)
    rgb[:, :40] = (220, 20, 20)  # red left half, blue right half: checks the BGR -> RGB order
    rgb[:, 40:] = (20, 20, 220)
    jpg = tmp_path / "front.jpg"
    cv2.imwrite(str(jpg), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"intrinsics": K.tolist(), "extrinsics": E.tolist()}))
    obs = load_observation([jpg, cam])
    assert obs.rgb.shape == (1, 64, 80, 3) and obs.intrinsics.shape == (1, 3, 3) and obs.workspace is None
    assert np.abs(obs.rgb[0, 10, 10].astype(int) - [220, 20, 20]).max() < 15
    assert np.abs(obs.rgb[0, 10, 70].astype(int) - [20, 20, 220]).max() < 15


def test_npz_with_images_inside(tmp_path: Path) -> None:
    _, rgb = _images(tmp_path)
    z = tmp_path / "obs.npz"
    np.savez(z, rgb=rgb, intrinsics=np.stack([K] * 3), extrinsics=np.stack([E] * 3),
             workspace_low=np.array([0.3, -0.2, 0.0]), workspace_high=np.array([0.7, 0.2, 0.12]))  # fmt: skip
    obs = load_observation([z])
    np.testing.assert_array_equal(obs.rgb, rgb)
    assert obs.extrinsics.shape == (3, 4, 4) and obs.workspace is not None


def test_npz_cameras_with_png_images(tmp_path: Path) -> None:
    paths, rgb = _images(tmp_path, 2)
    z = tmp_path / "cams.npz"
    np.savez(z, intrinsics=np.stack([K] * 2), extrinsics=np.stack([E] * 2))
    obs = load_observation([*paths, z])
    assert obs.views == 2
    np.testing.assert_array_equal(obs.rgb, rgb)


def test_bad_observations(tmp_path: Path) -> None:
    paths, _ = _images(tmp_path)
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"intrinsics": [K.tolist()] * 2, "extrinsics": [E.tolist()] * 3}))
    with pytest.raises(ValidationError, match="'intrinsics' has shape"):
        load_observation([*paths, cam])
    with pytest.raises(UsageError, match="exactly one camera file"):
        load_observation(paths)
    with pytest.raises(UsageError, match="does not exist"):
        load_observation([tmp_path / "nope.png", cam])
    cam.write_text(json.dumps({"intrinsics": [K.tolist()] * 3}))
    with pytest.raises(ValidationError, match="'extrinsics' is missing"):
        load_observation([*paths, cam])
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    cam.write_text(json.dumps({"intrinsics": K.tolist(), "extrinsics": E.tolist()}))
    with pytest.raises(UsageError, match="cannot read image"):
        load_observation([broken, cam])
    cam.write_text(
        json.dumps(
            {"intrinsics": K.tolist(), "extrinsics": E.tolist(), "workspace": {"low": [0, 0, 0], "high": [0, 1, 1]}}
        )
    )
    with pytest.raises(ValidationError, match="low < high"):
        load_observation([paths[0], cam])
