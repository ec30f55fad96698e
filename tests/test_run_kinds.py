"""One table of run kinds (common/run_kinds.py): each row's manifest class and loader exist and
agree with it, no loader sits above inference/, and every run manifest of the schema export is a row."""

from __future__ import annotations

from test_layers import LAYERS

from graspnerf_cli.commands.schema_export import manifest_models
from graspnerf_cli.common.run_kinds import BY_KIND, GRASP_MODEL_KINDS, RUN_KINDS, resolve, stage_of
from graspnerf_cli.common.run_manifest import RunManifest


def test_every_row_names_its_own_manifest_class() -> None:
    assert len(BY_KIND) == len(RUN_KINDS)
    for k in RUN_KINDS:
        cls = resolve(k.manifest)
        assert issubclass(cls, RunManifest), k.manifest
        assert cls.expected_kind() == k.kind, k.manifest


def test_the_loaders_exist_and_sit_no_higher_than_inference() -> None:
    assert GRASP_MODEL_KINDS == ("grasp_model", "grasp_ensemble", "pick_model")
    for kind in GRASP_MODEL_KINDS:
        name = BY_KIND[kind].loader
        assert callable(resolve(name)), name
        package = name.split(":")[0].split(".")[1]
        assert LAYERS.index(package) <= LAYERS.index("inference"), f"{name}: inference/load.py would import upward"


def test_every_run_manifest_of_the_schema_export_is_a_row() -> None:
    exported = {m for m in manifest_models().values() if issubclass(m, RunManifest)}
    assert exported == {resolve(k.manifest) for k in RUN_KINDS}


def test_stage_names() -> None:
    assert [stage_of(k.kind) for k in RUN_KINDS] == [
        "pretrain", "transfer", "ensemble", "train-baseline", "evaluate", "declutter"
    ]  # fmt: skip
    assert stage_of("dataset") == "dataset" and stage_of(None) == "None"
