"""The grasp model shipped inside the package: verified on load, used when no --model is given, and the
README's first command (a grasp from the example observation folder) agrees with the dataset scene."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.models import shipped
from graspnerf_cli.models.shipped import FILES, resolve_model, shipped_dir, verify_shipped

runner = CliRunner()
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scene0"
FAST = ["--preset", "smoke", "--precision", "fp32", "--json"]


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_shipped_files_verify_and_are_small():
    card = verify_shipped("general")
    folder = shipped_dir("general")
    total = sum((folder / f).stat().st_size for f in (*FILES, "card.json"))
    assert total <= 5 * 2**20
    assert card.lineage and card.made_with and card.commit and card.hardware
    assert set(card.test) == {"single-test", "multi-A-test", "multi-B-test", "multi-C-test"}
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["weights_contents"] == "full"
    text = (folder / "manifest.json").read_text() + (folder / "card.json").read_text()
    assert "/work/" not in text and "/home/" not in text and "/tmp/" not in text  # no machine's paths


def test_model_names_resolve():
    logged = []
    assert resolve_model(None, logged.append) == shipped_dir("general")
    assert logged and "shipped 'general' model" in logged[0]
    assert resolve_model("general") == shipped_dir("general")
    assert resolve_model("runs/grasp/x") == Path("runs/grasp/x")
    assert resolve_model("./general") == Path("general")


def test_models_list_shows_the_shipped_model():
    res = _invoke("models", "list", "--json")
    assert res.exit_code == 0, res.output
    (entry,) = [m for m in json.loads(res.stdout) if m["name"] == "general"]
    assert entry["default"] and entry["test"]["multi-B-test"]["best_success_mm"] > 0


@pytest.fixture
def damaged_copy(tmp_path, monkeypatch):
    """The shipped folder copied, with one flipped byte in its weights, standing in for the package's."""
    folder = tmp_path / "general"
    shutil.copytree(shipped_dir("general"), folder)
    weights = folder / "weights.safetensors"
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    monkeypatch.setattr(shipped, "shipped_dir", lambda name: tmp_path / name)
    return folder


def test_a_damaged_shipped_weight_file_exits_3_naming_it(damaged_copy):
    res = _invoke("optimize", "--observation", EXAMPLE, *FAST)
    assert res.exit_code == 3
    assert "weights.safetensors" in res.output and "sha256" in res.output


def test_observation_folder_needs_its_camera_file_and_image_names(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    res = _invoke("optimize", "--observation", empty, *FAST)
    assert res.exit_code == 2 and "cameras.json" in res.output
    nameless = tmp_path / "nameless"
    shutil.copytree(EXAMPLE, nameless)
    doc = json.loads((nameless / "cameras.json").read_text())
    del doc["images"]
    (nameless / "cameras.json").write_text(json.dumps(doc))
    res = _invoke("optimize", "--observation", nameless, *FAST)
    assert res.exit_code == 2 and "'images'" in res.output


def test_the_example_folder_is_the_dataset_scene_and_gives_its_grasp(tmp_path):
    """examples/scene0 is scene 0 of `gen-scenes --set B --split test` (seed 0): exported again it is
    the same bytes, and optimize gives the same top grasp on the folder as on the dataset scene."""
    store = tmp_path / "store"
    res = _invoke("gen-scenes", "--set", "B", "--episodes", 1, "--split", "test", "--out", store)
    assert res.exit_code == 0, res.output
    again = tmp_path / "scene0"
    res = _invoke("datasets", "export-observation", "multi-B-test", "--scene", 0, "--out", again, "--store", store)
    assert res.exit_code == 0, res.output
    for f in ("front.png", "left.png", "right.png"):
        assert (again / f).read_bytes() == (EXAMPLE / f).read_bytes(), f
    assert json.loads((again / "cameras.json").read_text()) == json.loads((EXAMPLE / "cameras.json").read_text())
    png = tmp_path / "grasps.png"
    from_folder = _invoke("optimize", "--observation", EXAMPLE, "--png", png, *FAST)
    assert from_folder.exit_code == 0, from_folder.output
    ds = str(next((store / "multi-B-test").iterdir()))
    from_data = _invoke("optimize", "--model", "general", "--data", ds, "--scenes", "0", *FAST)
    assert from_data.exit_code == 0, from_data.output
    a = json.loads(from_folder.stdout)["scenes"][0]["best"]
    b = json.loads(from_data.stdout)["scenes"][0]["best"]
    assert a["x"] == pytest.approx(b["x"], abs=1e-6) and a["score"] == pytest.approx(b["score"], abs=1e-5)
    assert png.stat().st_size > 0


def test_export_refuses_an_existing_folder(tmp_path):
    res = _invoke("datasets", "export-observation", "whatever", "--scene", 0, "--out", EXAMPLE)
    assert res.exit_code == 2 and "already exists" in res.output
