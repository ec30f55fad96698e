"""`graspnerf transfer --data A --data B`: several training datasets, concatenated; lineage names all."""

from __future__ import annotations

import json

import pytest
from grasp_fixtures import invoke

from graspnerf_cli.data import generate_dataset, open_dataset
from graspnerf_cli.grasping.lineage import read_lineage
from graspnerf_cli.presets import resolve
from graspnerf_cli.training.multi_data import ConcatDatasets
from graspnerf_cli.training.transfer import TransferRequest
from graspnerf_cli.training.transfer_trainer import TransferTrainer


@pytest.fixture(scope="module")
def r_dataset(dataset_store, make_generation_config):
    """`multi-R-train@v1`: set R, 1 episode = 5 scenes, 64x80 (the fixture size)."""
    result = generate_dataset(make_generation_config("R", 1), dataset_store)
    with open_dataset(str(result.ref), store=dataset_store) as ds:
        yield ds


def _transfer(backbone, out, *data, extra=()):
    args = ["transfer", "--backbone", backbone, "--preset", "smoke", "--out", out, "--json", *extra]
    for d in data:
        args += ["--data", d]
    return invoke(*args)


def test_concatenation_keeps_scenes_and_separates_episodes(multi_dataset, r_dataset):
    cat = ConcatDatasets([multi_dataset, r_dataset])
    assert len(cat) == len(multi_dataset) + len(r_dataset) and cat.ref == f"{multi_dataset.ref}+{r_dataset.ref}"
    assert cat.locate(len(multi_dataset)) == (1, 0)
    first_r = cat[len(multi_dataset)]
    assert (first_r.rgb == r_dataset[0].rgb).all() and first_r.obj_shape[0] >= 100
    episodes = {cat[i].episode for i in range(len(cat))}
    assert len(episodes) == len({multi_dataset[i].episode for i in range(len(multi_dataset))}) + 1
    assert cat.fingerprint not in (multi_dataset.fingerprint, r_dataset.fingerprint)


def test_one_dataset_in_a_list_is_the_single_dataset_run(smoke_backbone, multi_dataset):
    cfg = resolve("transfer", "smoke")
    a = TransferTrainer(
        TransferRequest(data=str(multi_dataset.path), backbone=smoke_backbone, config=cfg, device="cpu")
    )
    b = TransferTrainer(
        TransferRequest(data=[str(multi_dataset.path)], backbone=smoke_backbone, config=cfg, device="cpu")
    )
    assert a.fingerprint() == b.fingerprint() and a.ds.ref == multi_dataset.ref


def test_transfer_on_two_datasets(smoke_backbone, multi_dataset, r_dataset, tmp_path):
    res = _transfer(smoke_backbone, tmp_path / "br", multi_dataset.path, r_dataset.path)
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "br" / "manifest.json").read_text())
    assert [d["fingerprint"] for d in m["datasets"]] == [multi_dataset.fingerprint, r_dataset.fingerprint]
    assert m["dataset"]["ref"] == multi_dataset.ref
    total = len(multi_dataset) + len(r_dataset)
    held = m["heldout_scenes"]
    assert m["train_observations"] == 3 * (total - len(held))
    # Whole episodes are held out: the last one, here R's only episode.
    assert held == list(range(len(multi_dataset), total))
    lineage = read_lineage(tmp_path / "br")
    assert lineage.grasp_sets == "B+R" and lineage.head == "multi-grasp"
    assert [d.set for d in lineage.grasp_datasets] == ["B", "R"]
    # The same inputs again: an identical run, skipped.
    again = _transfer(smoke_backbone, tmp_path / "br", multi_dataset.path, r_dataset.path)
    assert json.loads(again.stdout)["status"] == "skipped"


def test_single_dataset_manifest_has_no_datasets_list(smoke_backbone, multi_dataset, tmp_path):
    res = _transfer(smoke_backbone, tmp_path / "b", multi_dataset.path, extra=["--set", "epochs=1"])
    assert res.exit_code == 0, res.output
    m = json.loads((tmp_path / "b" / "manifest.json").read_text())
    assert m["datasets"] is None and m["dataset"]["fingerprint"] == multi_dataset.fingerprint
    lineage = read_lineage(tmp_path / "b")
    assert lineage.grasp_sets == "B" and [d.ref for d in lineage.grasp_datasets] == [multi_dataset.ref]


def test_mismatched_or_repeated_datasets_exit_2(
    smoke_backbone, multi_dataset, dataset_store, make_generation_config, tmp_path
):
    other = generate_dataset(make_generation_config("R", 1, name="r-small", image_size=(48, 64)), dataset_store)
    res = _transfer(smoke_backbone, tmp_path / "x", multi_dataset.path, other.ref.path)
    assert res.exit_code == 2 and "different image sizes" in res.output
    res = _transfer(smoke_backbone, tmp_path / "y", multi_dataset.path, multi_dataset.path)
    assert res.exit_code == 2 and "twice" in res.output
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def test_the_cpu_fused_preset_on_a_vit_backbone_exits_2_naming_the_mismatch(smoke_backbone, multi_dataset, tmp_path):
    res = invoke(
        "transfer",
        "--backbone",
        smoke_backbone,
        "--data",
        multi_dataset.path,
        "--preset",
        "cpu-fused",
        "--out",
        tmp_path / "x",
    )
    assert res.exit_code == 2, res.output
    assert "does not match backbone" in res.output and "cpu-fused" in res.output
    assert not (tmp_path / "x").exists()
