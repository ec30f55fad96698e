"""The run-manifest base: every run manifest is a `RunManifest`, and one of another schema version is
refused on read with exit 2 and a message that names both versions and the fix."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from grasp_fixtures import invoke

from graspnerf_cli.commands.schema_export import manifest_models
from graspnerf_cli.common.run_manifest import DatasetLink, RunManifest

RUN_KINDS = {"backbone", "grasp_model", "eval", "declutter", "pick_model"}  # RunDir.prepare's kinds


def test_every_run_manifest_model_is_a_run_manifest() -> None:
    runs = {
        name: m
        for name, m in manifest_models().items()
        if "kind" in m.model_fields and m.model_fields["kind"].default in RUN_KINDS
    }
    assert set(runs) == {
        "backbone_manifest",
        "grasp_model_manifest",
        "eval_manifest",
        "declutter_manifest",
        "pick_model_manifest",
    }
    for model in runs.values():
        assert issubclass(model, RunManifest), model


def test_one_dataset_link_type() -> None:
    from graspnerf_cli.baselines.pick_manifest import PickModelManifest
    from graspnerf_cli.training.backbone_manifest import BackboneManifest
    from graspnerf_cli.training.grasp_manifest import GraspModelManifest

    assert BackboneManifest.model_fields["datasets"].annotation == list[DatasetLink]
    assert GraspModelManifest.model_fields["dataset"].annotation is DatasetLink
    assert PickModelManifest.model_fields["dataset"].annotation is DatasetLink


def _with_version(src: Path, dst: Path, version: int) -> Path:
    shutil.copytree(src, dst)
    path = dst / "manifest.json"
    raw = json.loads(path.read_text())
    raw["schema_version"] = version
    path.write_text(json.dumps(raw, indent=2))
    return dst


@pytest.mark.parametrize(("version", "fix"), [(99, "newer graspnerf: upgrade graspnerf"), (0, "older graspnerf")])
def test_grasp_model_of_another_schema_version_exits_2(smoke_grasp_model, single_dataset, tmp_path, version, fix):
    model = _with_version(smoke_grasp_model, tmp_path / "model", version)
    res = invoke("evaluate", "--model", model, "--data", single_dataset.path, "--scenes", "0", "--preset", "smoke",
                 "--steps", "2", "--record", "2", "--out", tmp_path / "ev")  # fmt: skip
    assert res.exit_code == 2, res.output
    out = " ".join(res.output.split())
    assert f"schema version {version}," in out and "reads schema version 1" in out and fix in out
    assert "graspnerf transfer --force" in out


def test_backbone_of_another_schema_version_exits_2(smoke_backbone, single_dataset, tmp_path):
    backbone = _with_version(smoke_backbone, tmp_path / "bb", 2)
    res = invoke("transfer", "--backbone", backbone, "--data", single_dataset.path, "--preset", "smoke",
                 "--out", tmp_path / "g")  # fmt: skip
    assert res.exit_code == 2, res.output
    out = " ".join(res.output.split())
    assert "backbone manifest has schema version 2," in out and "reads schema version 1" in out
    assert "graspnerf pretrain --force" in out
