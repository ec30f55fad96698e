"""A release does not change a run's fingerprint: committed runs are recomputed from their manifests with
today's code and must give the fingerprint they were stored with (else `transfer`/`pretrain` would retrain
them and lineage checks would refuse them)."""

from __future__ import annotations

import json
from pathlib import Path

from graspnerf_cli import FINGERPRINT_CODE_VERSION, __version__
from graspnerf_cli.models.shipped import shipped_dir
from graspnerf_cli.training.backbone_manifest import BackboneManifest
from graspnerf_cli.training.grasp_manifest import GraspModelManifest
from graspnerf_cli.training.pretrain import run_fingerprint
from graspnerf_cli.training.transfer_config import grasp_model_fingerprint

ROOT = Path(__file__).resolve().parents[1]
# The fused-R backbone of "Does NeRF pretraining pay" (docs/RESULTS.md), found by fingerprint wherever
# results/ keeps it.
FUSED_R_BACKBONE = "7fcb9050548dc15f9ad52572780695e4f6b77dc774ed703b9e926144a3876918"


def _committed_backbone(fp: str) -> BackboneManifest:
    for path in sorted((ROOT / "results").rglob("manifest.json")):
        doc = json.loads(path.read_text())
        if doc.get("kind") == "backbone" and doc.get("fingerprint") == fp:
            return BackboneManifest.model_validate(doc)
    raise AssertionError(f"no committed backbone manifest with fingerprint {fp[:12]} under results/")


def test_the_shipped_model_fingerprint_is_recomputed_identical():
    m = GraspModelManifest.model_validate_json((shipped_dir("general") / "manifest.json").read_text())
    fp = grasp_model_fingerprint(
        m.config,
        m.backbone.fingerprint if m.backbone else None,
        m.vit_init,
        m.model,
        m.dataset.fingerprint,
        m.val_dataset.fingerprint if m.val_dataset else None,
    )
    assert fp == m.fingerprint


def test_a_committed_backbone_fingerprint_is_recomputed_identical():
    b = _committed_backbone(FUSED_R_BACKBONE)
    assert b.code_version == FINGERPRINT_CODE_VERSION
    assert run_fingerprint(b.datasets, b.val_datasets, b.config, b.vit_init) == b.fingerprint


def test_the_fingerprint_version_is_not_the_package_version_it_would_shift_with():
    # The package is released past the version the backbone fingerprints hash; were the two tied, this
    # release would have given every pretraining run a new fingerprint.
    assert FINGERPRINT_CODE_VERSION == "0.1.0"
    assert __version__ != FINGERPRINT_CODE_VERSION
