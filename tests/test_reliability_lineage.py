"""Reliability: lineage paths do not depend on the working directory. Writers record absolute
paths; readers resolve a relative one against the folder of the manifest that records it."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from grasp_fixtures import invoke

from graspnerf_cli.grasping.lineage import read_lineage


def test_evaluate_from_a_relative_cwd_records_absolute_paths(smoke_grasp_model, single_dataset, tmp_path, monkeypatch):
    # Everything given relative to a working directory, as in the quickstart.
    work = tmp_path / "work"
    work.mkdir()
    shutil.copytree(single_dataset.path.parent.parent, work / "datasets", dirs_exist_ok=True)
    shutil.copytree(smoke_grasp_model, work / "model")
    monkeypatch.chdir(work)
    res = invoke("evaluate", "--model", "model", "--data", "single-train", "--scenes", "0", "--preset", "smoke",
                 "--steps", "2", "--record", "2", "--out", "ev", "--json")  # fmt: skip
    assert res.exit_code == 0, res.output
    man = json.loads((work / "ev" / "manifest.json").read_text())
    for path in (man["dataset"]["path"], man["model"]["path"], man["model"]["grasp_dataset"]["path"]):
        assert Path(path).is_absolute(), path
    assert man["dataset"]["path"] == str(work / "datasets" / "single-train" / "v1")
    monkeypatch.chdir(tmp_path)  # after a cd, the recorded lineage still resolves
    lineage = read_lineage(Path(man["model"]["path"]))
    assert lineage.grasp_dataset.fingerprint == man["model"]["grasp_dataset"]["fingerprint"]


def test_relative_paths_resolve_against_the_manifest_folder(smoke_grasp_model, smoke_backbone, tmp_path, monkeypatch):
    model = tmp_path / "deep" / "model"
    shutil.copytree(smoke_grasp_model, model)
    path = model / "manifest.json"
    raw = json.loads(path.read_text())
    raw["dataset"]["path"] = os.path.relpath(raw["dataset"]["path"], model)
    raw["backbone"]["path"] = os.path.relpath(raw["backbone"]["path"], model)
    assert not Path(raw["backbone"]["path"]).is_absolute()
    path.write_text(json.dumps(raw))
    for cwd in (tmp_path, model, Path("/")):
        monkeypatch.chdir(cwd)
        lineage = read_lineage(model)
        assert lineage.backbone_run["path"] == str(Path(smoke_backbone).resolve())
        assert Path(lineage.path).is_absolute()
