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


def test_each_kind_has_one_version_constant_named_schema_version() -> None:
    import importlib
    import re

    from graspnerf_cli.data import layout
    from graspnerf_cli.data.manifest import DatasetManifest

    for k in RUN_KINDS:
        module_name = k.manifest.split(":")[0]
        module = importlib.import_module(module_name)
        cls = resolve(k.manifest)
        assert cls.model_fields["schema_version"].default == module.SCHEMA_VERSION, k.manifest
        source = open(module.__file__, encoding="utf-8").read()
        assert re.findall(r"^(\w*SCHEMA\w*) = \d", source, re.M) == ["SCHEMA_VERSION"], module_name
    assert isinstance(layout.SCHEMA_VERSION, int) and "schema_version" in DatasetManifest.model_fields
