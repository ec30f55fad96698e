"""Pretraining the fused Θ's Ω and Φ by rendering (leave-one-view-out), and transfer from such a backbone."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from grasp_fixtures import interrupted_copy
from safetensors.torch import load_file
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.inference.load import load_backbone, load_grasp_model
from graspnerf_cli.presets import resolve
from graspnerf_cli.training.pretrain_body import _choose_views
from graspnerf_cli.training.transfer_data import first_episodes

runner = CliRunner()
FUSED = ["--override", "model.vit_name=none", "--override", "model.conditioning=fused", "--precision", "fp32"]


def _invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def _json(result) -> dict:
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout[result.stdout.index("{") :])


def _pretrain(data, out, *extra):
    return _invoke("pretrain", "--data", data, "--preset", "smoke", *FUSED, "--out", out, "--json", *extra)


@pytest.fixture(scope="module")
def fused_backbone(multi_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("fused") / "nerf"
    return out, _json(_pretrain(multi_dataset.path, out))


class _FakeViews:
    """Only the shape `_choose_views` reads: N scenes of V cameras."""

    def __init__(self, n: int, v: int):
        self.rgb = np.zeros((n, v, 1, 1, 3), np.uint8)


@pytest.mark.parametrize("source_views, expected", [(0, 2), (1, 1)])
def test_leave_one_out_never_conditions_on_the_target(source_views, expected):
    cfg = resolve("pretrain", "smoke", overrides=["model.vit_name=none", "model.conditioning=fused"]).model_copy(
        update={"source_views": source_views}
    )
    views, train = _FakeViews(10, 3), np.arange(10)
    seen = set()
    for step in range(300):
        _, _, sources, target = _choose_views(views, train, cfg, step, rank=0)
        assert target not in sources
        assert len(sources) == expected and sources == sorted(set(sources))
        seen.add((tuple(sources), target))
    # every target is drawn, and with one source each of the two other cameras is
    assert {t for _, t in seen} == {0, 1, 2}
    assert len(seen) == (3 if expected == 2 else 6)


def test_single_conditioning_draw_is_unchanged():
    """A single-view run keeps its stream: one source and the target from one draw of two integers."""
    cfg = resolve("pretrain", "smoke")
    views, train = _FakeViews(10, 3), np.arange(10)
    for step in range(20):
        _, i, sources, t = _choose_views(views, train, cfg, step, rank=0)
        rng = np.random.default_rng([cfg.seed, step, 0])
        assert i == int(train[rng.integers(10)])
        assert [*sources, t] == [int(c) for c in rng.integers(3, size=2)]


def test_source_views_needs_a_fused_model():
    from graspnerf_cli.common.errors import UsageError

    with pytest.raises(UsageError, match="fused only"):
        resolve("pretrain", "smoke", overrides=["source_views=1"])


def test_cpu_fused_pretrain_preset_is_the_transfer_presets_network():
    """`transfer --preset cpu-fused --backbone RUN` needs the backbone to be the network it was tuned for."""
    pre = resolve("pretrain", "cpu-fused")
    tr = resolve("transfer", "cpu-fused")
    assert pre.model.fused and not pre.model.has_vit
    for key, value in tr.joint_model.items():
        assert getattr(pre.model, key) == value


def test_fused_pretrain_runs_and_resumes_byte_identical(fused_backbone, multi_dataset, tmp_path):
    out, first = fused_backbone
    assert first["status"] == "trained" and first["heldout_psnr"] is not None
    model, manifest = load_backbone(out)
    assert manifest.config.model.fused
    part = interrupted_copy(out, tmp_path / "part", keep="ckpt-00000004.pt")
    assert _json(_pretrain(multi_dataset.path, part, "--resume"))["status"] == "resumed"
    a, b = load_file(str(out / "weights.safetensors")), load_file(str(part / "weights.safetensors"))
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_render_of_a_fused_backbone_renders_each_camera_from_the_others(fused_backbone, multi_dataset, tmp_path):
    out, _ = fused_backbone
    png = tmp_path / "fig.png"
    res = _json(_invoke("render", "--model", out, "--data", multi_dataset.path, "--scene", 0, "--png", png, "--json"))
    assert [p["target"] for p in res["pairs"]] == ["front", "left", "right"]
    for p in res["pairs"]:
        assert p["target"] not in p["source"].split("+") and len(p["source"].split("+")) == 2
        assert np.isfinite(p["psnr"])
    assert png.stat().st_size > 0


@pytest.mark.parametrize("mode, contents", [("frozen", "head"), ("finetune", "full")])
def test_transfer_from_a_fused_backbone(fused_backbone, multi_dataset, tmp_path, mode, contents):
    out, _ = fused_backbone
    run = tmp_path / f"grasp-{mode}"
    res = _invoke(
        "transfer", "--backbone", out, "--data", multi_dataset.path, "--preset", "smoke",
        "--override", f"backbone_training={mode}", "--override", "obs_per_step=3", "--out", run, "--json",
    )  # fmt: skip
    summary = _json(res)
    assert summary["backbone_mode"] == ("frozen" if mode == "frozen" else "finetuned")
    model, manifest = load_grasp_model(run)
    assert manifest.weights_contents == contents and manifest.backbone is not None
    assert manifest.model.fused
    from graspnerf_cli.grasping.lineage import read_lineage
    from graspnerf_cli.reporting.table import FUSED_COLUMNS

    lineage = read_lineage(run)
    assert lineage.backbone == "fused multi-NeRF" and (lineage.head, lineage.backbone) in FUSED_COLUMNS
    nerf, _ = load_backbone(out)
    before = nerf.state_dict()
    after = model.nerf.state_dict()
    same = all(torch.equal(before[k], after[k]) for k in before)
    assert same == (mode == "frozen")  # fine-tuning moved Ω and Φ, freezing did not
    scene = multi_dataset[0]
    from graspnerf_cli.model.load import encode_observations

    feats = encode_observations(model, scene.rgb, scene.intrinsics, scene.extrinsics)
    x = torch.tensor([[0.5, 0.0, 0.03], [0.55, 0.05, 0.02]])
    d = torch.tensor([[0.0, 0.0, -1.0]]).expand(2, 3)
    K = torch.as_tensor(scene.intrinsics).float()
    E = torch.as_tensor(scene.extrinsics).float()
    assert torch.isfinite(model.objective(feats, K, E, x, d)).all()


def test_transfer_preset_must_match_the_backbone(fused_backbone, multi_dataset, tmp_path):
    out, _ = fused_backbone
    res = _invoke(
        "transfer", "--backbone", out, "--data", multi_dataset.path, "--preset", "smoke",
        "--override", "joint_model.mlp_width=64", "--out", tmp_path / "x",
    )  # fmt: skip
    assert res.exit_code == 2 and "joint_model.mlp_width" in res.output and "does not match" in res.output
    assert not (tmp_path / "x").exists()


def test_finetune_without_a_backbone_is_a_usage_error(multi_dataset, tmp_path):
    res = _invoke(
        "transfer", "--backbone", "none", "--data", multi_dataset.path, "--preset", "smoke",
        "--override", "backbone_training=finetune", "--out", tmp_path / "x",
    )  # fmt: skip
    assert res.exit_code == 2 and "needs a backbone run" in res.output


def test_first_episodes_keeps_whole_episodes_in_order():
    episodes = [3, 3, 1, 1, 1, 7, 7]
    assert first_episodes(episodes, None) == list(enumerate(episodes))
    assert first_episodes(episodes, 1) == [(2, 1), (3, 1), (4, 1)]
    assert [i for i, _ in first_episodes(episodes, 2)] == [0, 1, 2, 3, 4]
    from graspnerf_cli.common.errors import ValidationError

    with pytest.raises(ValidationError, match="has 3 episodes"):
        first_episodes(episodes, 4)


def test_train_episodes_trains_on_the_first_episodes_only(multi_dataset, single_dataset, tmp_path):
    assert resolve("transfer", "smoke", overrides=["train_episodes=1"]).train_episodes == 1
    run = tmp_path / "g"
    res = _invoke(
        "transfer", "--backbone", "none", "--data", multi_dataset.path, "--val-data", single_dataset.path,
        "--preset", "quick-nonerf", "--override", "epochs=1", "--override", "eval_every_epochs=1",
        "--override", "train_episodes=1", "--out", run, "--json",
    )  # fmt: skip
    _json(res)
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["train_observations"] == 5 * 3  # the first episode's five scenes, three views each
    bad = _invoke(
        "transfer", "--backbone", "none", "--data", multi_dataset.path, "--preset", "smoke",
        "--override", "train_episodes=3", "--out", tmp_path / "bad",
    )  # fmt: skip
    assert bad.exit_code == 2 and "train_episodes=3" in bad.output


def test_val_data_that_is_the_training_data_is_refused(multi_dataset, tmp_path):
    res = _invoke(
        "transfer", "--backbone", "none", "--data", multi_dataset.path, "--val-data", multi_dataset.path,
        "--preset", "smoke", "--out", tmp_path / "x",
    )  # fmt: skip
    assert res.exit_code == 2 and "is one of the training datasets" in res.output
    assert not (tmp_path / "x").exists()


def test_pretrain_val_data_that_is_the_training_data_is_refused(multi_dataset, tmp_path):
    res = _invoke(
        "pretrain", "--data", multi_dataset.path, "--val-data", multi_dataset.path, "--preset", "smoke",
        "--out", tmp_path / "x",
    )  # fmt: skip
    assert res.exit_code == 2 and "is one of the training datasets" in res.output
    assert not (tmp_path / "x").exists()


def test_rays_per_step_has_an_upper_bound():
    from graspnerf_cli.common.errors import UsageError

    with pytest.raises(UsageError, match="rays_per_step"):
        resolve("pretrain", "smoke", overrides=["rays_per_step=1000000000"])


def test_render_checks_the_datasets_bytes(fused_backbone, multi_dataset, tmp_path):
    import shutil as _shutil

    out, _ = fused_backbone
    data = tmp_path / "data"
    _shutil.copytree(multi_dataset.path, data)
    shard = sorted(data.glob("*.h5"))[0]
    raw = bytearray(shard.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    shard.write_bytes(bytes(raw))
    res = _invoke("render", "--model", out, "--data", data, "--scene", 0)
    assert res.exit_code == 3 and shard.name in res.output
