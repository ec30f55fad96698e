"""Reliability: numbers are checked at the config boundary (finite, within bounds), so a bad value
is exit 2 before any work instead of a silent result or a failure after training started."""

from __future__ import annotations

import json

import pytest
from grasp_fixtures import invoke

from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.grasping.search.config import make_config
from graspnerf_cli.presets import resolve


@pytest.mark.parametrize(
    "kw",
    [
        {"lr": float("inf")},
        {"lr": float("nan")},
        {"lr": 1e9},
        {"decay": float("nan")},
        {"direction": (0.0, 0.0, float("-inf"))},
        {"cem_elite": float("nan")},
    ],
)
def test_optimize_config_rejects_non_finite_and_out_of_range(kw):
    with pytest.raises(UsageError, match="invalid --"):
        make_config(**kw)


def test_optimize_cli_lr_inf_is_exit_2(tmp_path):
    res = invoke("optimize", "--model", tmp_path, "--data", "x", "--lr", "inf")
    assert res.exit_code == 2 and "--lr" in res.stderr and "finite" in res.stderr


@pytest.mark.parametrize(
    "override",
    [
        "lr=Infinity",
        "lr=NaN",
        "lr=-1",
        "near_distance=[0.01,1e9]",
        "near_distance=[NaN,0.02]",
        "head.spacing=Infinity",
        "heldout_fraction=NaN",
        "seed=-5",
    ],
)
def test_transfer_config_rejects(override):
    with pytest.raises(UsageError, match="transfer config field"):
        resolve("transfer", "smoke", overrides=[override])


@pytest.mark.parametrize(
    "data",
    [
        {"lr_phi": float("inf")},
        {"lr_omega": float("nan")},
        {"object_ray_fraction": float("nan")},
        {"render": {"box_margin": float("inf")}},
        {"model": {"pe_scale": float("inf")}},
        {"lr_final_factor": float("nan")},
    ],
)
def test_pretrain_config_file_rejects_non_finite(tmp_path, data):
    f = tmp_path / "cfg.json"
    f.write_text(json.dumps(data))  # json writes Infinity / NaN, which json.loads accepts
    with pytest.raises(UsageError, match="pretrain config field"):
        resolve("pretrain", "smoke", f)


def test_pretrain_lr_phi_infinity_fails_before_training(multi_dataset, tmp_path):
    f = tmp_path / "cfg.json"
    f.write_text('{"lr_phi": Infinity}')
    out = tmp_path / "run"
    res = invoke("pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", out, "--config", f)
    assert res.exit_code == 2 and "lr_phi" in res.stderr
    assert "--resume" not in res.stderr and not out.exists()


def test_divergence_without_checkpoint_does_not_point_at_resume(multi_dataset, tmp_path):
    out = tmp_path / "nan"
    res = invoke("pretrain", "--preset", "smoke", "--data", multi_dataset.path, "--out", out,
                 "--lr-omega", "1e30", "--lr-phi", "1e30", "--warmup", "0")  # fmt: skip
    assert res.exit_code == 4
    assert "no checkpoint was written yet" in res.stderr and "then --resume" not in res.stderr


def test_valid_configs_are_unchanged():
    # The bounds reject nothing the presets use: their dumps (part of every fingerprint) are the same.
    for preset in ("smoke", "cpu", "paper"):
        assert resolve("pretrain", preset).preset == preset
        assert resolve("transfer", preset).preset == preset
    assert make_config().lr == 0.05
