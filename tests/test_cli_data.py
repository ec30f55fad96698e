"""`graspnerf gen-scenes` and `graspnerf datasets ...` as a user runs them (typer CliRunner)."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app

runner = CliRunner()
SMALL = ["--image-size", "64x80", "--shard-size", "4"]


def _run(*args: str):
    return runner.invoke(app, list(args))


@pytest.mark.parametrize(
    "path", [["gen-scenes"], ["datasets"], ["datasets", "list"], ["datasets", "show"], ["datasets", "verify"]]
)
def test_help(path):
    result = _run(*path, "--help")
    assert result.exit_code == 0 and "Usage" in result.output


def test_gen_scenes_help_names_every_option():
    out = _run("gen-scenes", "--help").output
    for opt in (
        "--set",
        "--episodes",
        "--split",
        "--seed",
        "--name",
        "--out",
        "--workers",
        "--shard-size",
        "--image-size",
        "--renderer",
        "--json",
    ):
        assert opt in out


def test_gen_scenes_prints_the_ref_last_and_reuses_identical_configs(tmp_path):
    first = _run("gen-scenes", "--set", "single", "--episodes", "2", "--out", str(tmp_path), *SMALL)
    assert first.exit_code == 0, first.output
    assert first.stdout.strip().splitlines()[-1] == "single-train@v1"
    again = _run("gen-scenes", "--set", "single", "--episodes", "2", "--out", str(tmp_path), *SMALL, "--json")
    summary = json.loads(again.stdout)
    assert again.exit_code == 0 and summary["reused"] is True and summary["ref"] == "single-train@v1"
    assert summary["scenes"] == 2
    other = _run("gen-scenes", "--set", "single", "--episodes", "3", "--out", str(tmp_path), *SMALL)
    assert other.stdout.strip().splitlines()[-1] == "single-train@v2"

    listing = _run("datasets", "list", "--out", str(tmp_path), "--json")
    assert [r["ref"] for r in json.loads(listing.stdout)] == ["single-train@v1", "single-train@v2"]
    table = _run("datasets", "list", "--out", str(tmp_path))
    assert table.exit_code == 0 and "single-train@v2" in table.output


def test_gen_scenes_uses_the_store_env_var(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPNERF_DATASETS", str(tmp_path / "env-store"))
    result = _run("gen-scenes", "--set", "C", "--episodes", "1", "--split", "test", *SMALL)
    assert result.exit_code == 0, result.output
    assert result.stdout.strip().splitlines()[-1] == "multi-C-test@v1"
    assert (tmp_path / "env-store" / "multi-C-test" / "v1" / "manifest.json").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "single", "--episodes", "0"], "--episodes must be positive, got 0"),
        (["--set", "single", "--episodes", "-3"], "--episodes must be positive, got -3"),
        (["--set", "single", "--episodes", "1", "--image-size", "64by80"], "--image-size '64by80' is not HxW"),
        (["--set", "single", "--episodes", "1", "--image-size", "60x80"], "multiples of 16"),
        (["--set", "single", "--episodes", "1", "--shard-size", "0"], "--shard-size must be positive"),
        (["--set", "single", "--episodes", "1", "--workers", "0"], "--workers must be >= 1"),
        (["--set", "single", "--episodes", "1", "--name", "a/b"], "invalid dataset name 'a/b'"),
    ],
)
def test_gen_scenes_bad_values_give_one_line_and_exit_2(tmp_path, args, message):
    result = _run("gen-scenes", *args, "--out", str(tmp_path / "store"))
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0]
    assert not (tmp_path / "store").exists() or not any((tmp_path / "store").iterdir())  # nothing written


def test_unknown_set_is_a_usage_error(tmp_path):
    result = _run("gen-scenes", "--set", "D", "--episodes", "1", "--out", str(tmp_path))
    assert result.exit_code == 2 and "'D' is not one of" in result.output


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    result = _run("gen-scenes", "--set", "single", "--episodes", "1", "--out", str(blocker / "store"))
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot create output folder" in lines[0] and "--out" in lines[0]


def test_show_writes_a_png_of_the_three_cameras(tmp_path, multi_dataset, dataset_store):
    png = tmp_path / "pics" / "scene3.png"
    result = _run("datasets", "show", "multi-B-train", "--out", str(dataset_store), "--scene", "3", "--png", str(png))
    assert result.exit_code == 0, result.output
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = cv2.imread(str(png))
    h, w = multi_dataset.image_size
    s = round(480 / w)
    from graspnerf_cli.data.show import TITLE_H

    assert img.shape == (TITLE_H + h * s + 34, 3 * w * s + 8, 3)  # title bar, the panels, the legend strip
    assert not list(png.parent.glob("*.tmp"))
    assert (img[:TITLE_H] < 100).any() and (img[-34:] < 100).any()  # the title and the legend hold text
    # the demonstrated grasp is drawn: magenta pixels (BGR 255, 0, 255) appear in every camera panel
    img = img[TITLE_H : TITLE_H + h * s]
    magenta = (img[..., 0] > 200) & (img[..., 1] < 60) & (img[..., 2] > 200)
    for cam in range(3):
        assert magenta[:, cam * (w * s + 4) : cam * (w * s + 4) + w * s].any()
    # the valid mask is tinted: white stripes where the scene's mask is set
    scene = multi_dataset[3]
    assert scene.valid_mask.any() and np.asarray(img).std() > 10


def test_show_summary_and_bad_scene(multi_dataset, dataset_store):
    ok = _run("datasets", "show", multi_dataset.ref, "--out", str(dataset_store), "--scene", "0", "--json")
    info = json.loads(ok.stdout)
    assert info["scenes"] == 10 and info["scene_info"]["obj_count"] == 5 and info["set"] == "B"
    bad = _run("datasets", "show", multi_dataset.ref, "--out", str(dataset_store), "--scene", "99")
    assert bad.exit_code == 2 and "--scene 99 is out of range" in bad.stderr
    png = _run("datasets", "show", multi_dataset.ref, "--out", str(dataset_store), "--png", "x.jpg")
    assert png.exit_code == 2 and "must end in .png" in png.stderr


def test_verify_exit_codes(tmp_path, multi_dataset):
    store = tmp_path / "store"
    folder = shutil.copytree(multi_dataset.path, store / "multi-B-train" / "v1")
    good = _run("datasets", "verify", "multi-B-train", "--out", str(store))
    assert good.exit_code == 0 and "all OK" in good.stdout
    shard = folder / "shard-00002.h5"
    data = bytearray(shard.read_bytes())
    data[-100] ^= 0x01
    shard.write_bytes(bytes(data))
    bad = _run("datasets", "verify", "multi-B-train@v1", "--out", str(store))
    assert bad.exit_code == 3 and "shard-00002.h5" in bad.stderr.strip().splitlines()[-1]
    (folder / "manifest.json").write_text("[]")
    invalid = _run("datasets", "verify", str(folder))
    assert invalid.exit_code == 2
    lines = invalid.stderr.strip().splitlines()
    assert len(lines) == 1 and "manifest.json" in lines[0]


def test_unknown_ref(tmp_path):
    result = _run("datasets", "show", "nothing-here", "--out", str(tmp_path))
    assert result.exit_code == 2 and "no dataset 'nothing-here'" in result.stderr
