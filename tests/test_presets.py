"""The preset registry (graspnerf_cli/presets.py) and the one config system: every preset builds, the
quickstart's presets are the configs its shell flags made, and every stage command takes --config
and --override with the same rules."""

from __future__ import annotations

import json

import pytest
from grasp_fixtures import invoke

from graspnerf_cli.baselines.pick_config import PickConfig
from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.grasping.search.config import OptimizeConfig
from graspnerf_cli.presets import PRESETS, STAGES, get_preset, resolve
from graspnerf_cli.training.presets import PretrainConfig
from graspnerf_cli.training.transfer_config import TransferConfig

CONFIG_TYPES = {
    "pretrain": PretrainConfig,
    "transfer": TransferConfig,
    "optimize": OptimizeConfig,
    "train-baseline": PickConfig,
}
STAGE_COMMANDS = ["pretrain", "transfer", "train-baseline", "optimize", "evaluate", "execute", "declutter"]


@pytest.mark.parametrize(("stage", "name"), [(s, n) for s in PRESETS for n in PRESETS[s]])
def test_every_preset_builds(stage: str, name: str) -> None:
    preset = get_preset(stage, name)
    cfg = resolve(stage, name)
    assert isinstance(cfg, CONFIG_TYPES[stage])
    if hasattr(cfg, "preset"):
        assert cfg.preset == preset.base  # what the run records: the base it started from
    assert preset.description


def test_registry_covers_every_stage_and_base_preset() -> None:
    assert tuple(PRESETS) == STAGES
    for stage in STAGES:
        assert {"smoke", "cpu", "paper"} <= set(PRESETS[stage])
    assert {"pretrain", "transfer", "optimize"} <= {s for s in STAGES if "quick" in PRESETS[s]}


def test_quick_presets_are_the_quickstart_flags(tmp_path) -> None:
    """What pipelines/quickstart.sh passed before the registry had `quick`: the same configs, so the
    same fingerprints and manifests."""
    f = tmp_path / "pretrain-quick.json"
    f.write_text('{"eval_every": 1000, "eval_scenes": 4, "val_scenes": 4, "checkpoint_every": 100, "log_every": 10}')
    assert resolve("pretrain", "quick") == resolve("pretrain", "smoke", f, steps=1500, rays_per_step=256)
    assert resolve("transfer", "quick") == resolve("transfer", "smoke", overrides=["epochs=40", "eval_every_epochs=40"])
    joint = ["epochs=12", "eval_every_epochs=12", "joint_model.vit_name=none", "joint_model.local_dim=32",
             "joint_model.local_layers=4", "joint_model.mlp_width=128", "joint_model.mlp_blocks=3",
             "head.width=128", "candidates=1024", "near_negatives=256"]  # fmt: skip
    assert resolve("transfer", "quick-nonerf") == resolve("transfer", "smoke", overrides=joint)
    assert resolve("optimize", "quick") == resolve("optimize", "cpu", candidates=4096)


def test_cpu_general_is_cpu_fused_for_ten_epochs() -> None:
    """The general model's members were measured as cpu-fused with these two overrides: the preset is
    that config, so runs made either way share a fingerprint."""
    fused = resolve("transfer", "cpu-fused", overrides=["epochs=10", "eval_every_epochs=10"])
    assert resolve("transfer", "cpu-general") == fused
    assert resolve("transfer", "cpu-general", overrides=["seed=2"]).seed == 2


def test_the_method_rules_apply_on_every_construction_path() -> None:
    """The cpu preset's halving and polish are gradient ascent's (its ``gradient_ascent`` group): the
    config's validator applies them, however the config is built."""
    cpu = PRESETS["optimize"]["cpu"].values
    assert OptimizeConfig.model_validate(cpu).halving == (2, 4, 6, 8) == resolve("optimize", "cpu").halving
    for method in ("cem", "random"):
        direct = OptimizeConfig.model_validate({**cpu, "method": method})
        assert (direct.halving, direct.polish_mm) == ((), 0.0)
        assert direct == resolve("optimize", "cpu", method=method)
    short = OptimizeConfig(**cpu, steps=5, record=(5,))  # a shorter run keeps the halving steps before its last
    assert short.halving == (2, 4) and short.polish_mm == 4.0
    assert OptimizeConfig(**cpu, halving=(), polish_mm=0.0).evaluations == OptimizeConfig(candidates=2048).evaluations


def test_the_pretrain_presets_train_the_shapes_a_backbone_free_transfer_builds() -> None:
    from graspnerf_cli.training.transfer_config import joint_model_config

    for name in ("smoke", "cpu", "paper"):
        model = resolve("pretrain", name).model
        assert joint_model_config(name, model.image_size) == model


def test_layers_apply_in_order(tmp_path) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"epochs": 3, "head": {"width": 24}}))
    cfg = resolve("transfer", "smoke", config_file=f, overrides=["epochs=5"])
    assert cfg.epochs == 5 and cfg.head.width == 24
    y = tmp_path / "c.yaml"
    y.write_text("top_k: 7\nchunk: 128\n")
    opt = resolve("optimize", "smoke", config_file=y, overrides=["direction=[0, 0, -1]"], candidates=64)
    assert (opt.top_k, opt.chunk, opt.candidates) == (7, 128, 64)
    assert resolve("pretrain", "smoke", overrides=["steps=9"], steps=11).steps == 11  # flags win
    assert resolve("train-baseline", "smoke", overrides=["steps=4"]).steps == 4


@pytest.mark.parametrize(
    ("build", "needle"),
    [
        (lambda: resolve("transfer", "smoke", overrides=["head.widht=3"]), "width"),
        (lambda: resolve("transfer", "smoke", overrides=["epoch=3"]), "epochs"),
        (lambda: resolve("pretrain", "smoke", overrides=["stepz=3"]), "rays_per_step"),
        (lambda: resolve("optimize", "smoke", overrides=["topk=3"]), "top_k"),
        (lambda: resolve("train-baseline", "smoke", overrides=["stepz=3"]), "pixel_mm"),
    ],
)
def test_unknown_keys_list_the_valid_ones(build, needle) -> None:
    with pytest.raises(UsageError, match="unknown .* config key") as exc:
        build()
    assert needle in (exc.value.hint or "")


def test_unknown_preset_lists_the_known_ones() -> None:
    with pytest.raises(UsageError, match="unknown transfer preset 'fast'") as exc:
        get_preset("transfer", "fast")
    assert "quick-nonerf" in (exc.value.hint or "")


@pytest.mark.parametrize("command", STAGE_COMMANDS)
def test_every_stage_command_takes_config_and_override(command: str) -> None:
    args = [command, "--help"] if command != "train-baseline" else [command, "transporter", "--help"]
    res = invoke(*args)
    assert res.exit_code == 0, res.output
    assert "--config" in res.output and "--override" in res.output


@pytest.mark.parametrize(
    "args",
    [
        ["transfer", "--backbone", "none", "--data", "x", "--override", "nope=1"],
        ["train-baseline", "transporter", "--data", "x", "--override", "nope=1"],
        ["pretrain", "--data", "x", "--override", "nope=1"],
        ["optimize", "--model", "x", "--data", "x", "--override", "nope=1"],
        ["evaluate", "--model", "x", "--data", "x", "--override", "nope=1"],
        ["declutter", "--method", "oracle", "--set", "single", "--episodes", "1", "--override", "nope=1"],
        ["execute", "--data", "x", "--scene", "0", "--grasp", "0.5", "0", "0.05", "--override", "nope=1"],
    ],
)
def test_every_stage_rejects_an_unknown_override_before_reading_inputs(args, tmp_path) -> None:
    res = invoke(*args, "--out", tmp_path / "o") if args[0] not in ("execute",) else invoke(*args)
    assert res.exit_code == 2, res.output
    assert "unknown" in res.stderr and "nope" in res.stderr and "valid keys" in res.stderr


def test_set_is_a_deprecated_override(tmp_path) -> None:
    res = invoke("transfer", "--backbone", "none", "--data", "x", "--set", "nope=1", "--out", tmp_path / "o")
    assert res.exit_code == 2
    warnings = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "--override" in warnings[0]
    assert "unknown transfer config key 'nope'" in res.stderr
