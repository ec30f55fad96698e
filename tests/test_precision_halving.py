"""The precision policy, successive halving, distinct top-k (NMS) and sharded evaluation under torchrun."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.precision import cpu_flags, fp32_region, native_bf16, resolve_precision
from graspnerf_cli.grasping import make_config
from graspnerf_cli.grasping.search.objective import ThetaObjective
from graspnerf_cli.grasping.search.optimize import gradient_ascent
from graspnerf_cli.grasping.search.result import select

runner = CliRunner()
WS = (np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.2]))


# -- precision ---------------------------------------------------------------------------------
def test_auto_is_bf16_only_with_native_cpu_support() -> None:
    assert resolve_precision("auto", "cpu", flags=frozenset({"avx512f", "amx_bf16"})).name == "bf16"
    assert resolve_precision("auto", "cpu", flags=frozenset({"avx512_bf16"})).name == "bf16"
    chosen = resolve_precision("auto", "cpu", flags=frozenset({"avx512f", "avx2"}))
    assert chosen.name == "fp32" and "emulated" in chosen.reason
    assert resolve_precision("fp32", "cpu", flags=frozenset({"amx_bf16"})).name == "fp32"


def test_bf16_without_native_support_warns_and_names_the_slowdown() -> None:
    with pytest.warns(RuntimeWarning, match="slower than fp32"):
        p = resolve_precision("bf16", "cpu", flags=frozenset({"avx2"}))
    assert p.name == "bf16"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resolve_precision("bf16", "cpu", flags=frozenset({"amx_bf16"}))  # native: no warning


def test_cpu_flags_are_read_from_cpuinfo(tmp_path) -> None:
    f = tmp_path / "cpuinfo"
    f.write_text("processor\t: 0\nflags\t\t: fpu sse avx512f amx_bf16 amx_tile\n\nprocessor\t: 1\n")
    cpu_flags.cache_clear()
    try:
        assert {"amx_bf16", "avx512f"} <= cpu_flags(str(f))
        assert native_bf16("cpu", cpu_flags(str(f)))[0]
    finally:
        cpu_flags.cache_clear()


def test_geometry_stays_fp32_under_bf16_autocast() -> None:
    """The frame change and γ(x) inside VisionNeRF.mlp_input do not drop to bf16 under autocast."""
    from graspnerf_cli.model import ModelConfig, VisionNeRF

    torch.manual_seed(0)
    cfg = ModelConfig(image_size=(32, 48), reassemble_dim=8, global_dim=8, local_dim=4, mlp_width=16, mlp_blocks=2)
    nerf = VisionNeRF(cfg).eval()
    feats = torch.randn(1, cfg.feature_dim, 16, 24)
    K = torch.tensor([[[40.0, 0, 23.5], [0, 40.0, 15.5], [0, 0, 1]]])
    E = torch.eye(4)[None].clone()
    E[0, 2, 3] = 0.7
    x = torch.rand(1, 50, 3) * 0.2
    d = torch.tensor([0.0, 0.0, -1.0]).expand(1, 50, 3)
    ref = nerf.mlp_input(feats, K, E, x, d)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = nerf.mlp_input(feats, K, E, x, d)
        assert torch.is_autocast_enabled("cpu")
        with fp32_region(x):
            assert not torch.is_autocast_enabled("cpu")
    assert got.dtype == torch.float32
    torch.testing.assert_close(got, ref, rtol=0, atol=0)


def test_bf16_theta_scores_stay_fp32_and_close(smoke_grasp_model, single_dataset) -> None:
    from graspnerf_cli.inference.load import encode_observations, load_grasp_model

    model, _ = load_grasp_model(smoke_grasp_model, "cpu")
    scene = single_dataset[0]
    feats = encode_observations(model, scene.rgb, scene.intrinsics, scene.extrinsics)
    x = torch.rand(300, 3, generator=torch.Generator().manual_seed(0)) * 0.3 + torch.tensor([0.35, -0.15, 0.0])
    fp32 = ThetaObjective(model, feats, scene.intrinsics, scene.extrinsics, range(3))
    bf16 = ThetaObjective(
        model,
        feats,
        scene.intrinsics,
        scene.extrinsics,
        range(3),
        precision=resolve_precision("bf16", "cpu", warn=False),
    )
    a, b = fp32(x), bf16(x)
    assert b.dtype == torch.float32
    scale = float(a.abs().max()) + 1e-6
    assert float((a - b).abs().max()) < 0.05 * scale  # bf16 layers: a few per cent at most
    assert torch.corrcoef(torch.stack([a, b]))[0, 1] > 0.99


# -- successive halving ----------------------------------------------------------------------
def bowl(x: torch.Tensor) -> torch.Tensor:
    return -((x - torch.tensor([0.3, 0.6, 0.05], dtype=x.dtype)) ** 2).sum(-1)


class Recorder:
    """The objective, noting how many candidates each call saw."""

    def __init__(self):
        self.sizes: list[int] = []

    def __call__(self, x):
        self.sizes.append(int(x.shape[0]))
        return bowl(x)


def test_halving_drops_the_lower_half_after_each_listed_step() -> None:
    cfg = make_config(candidates=64, steps=8, record=(4, 8), halving=(2, 4, 6), chunk=1024)
    rec = Recorder()
    res = gradient_ascent(rec, WS, cfg, seed=0)
    assert rec.sizes == [64, 64, 64, 32, 32, 16, 16, 8, 8]  # scores at x_0..x_8; halved after 2, 4, 6
    assert res.evaluations == sum(rec.sizes) == cfg.evaluations
    assert res.records[8].positions.shape == (5, 3)
    # The survivors of a halving are the best half at that step: on a bowl they keep converging.
    assert np.linalg.norm(res.records[8].positions[0] - [0.3, 0.6, 0.05]) < 0.05


def test_no_halving_is_the_paper_algorithm_unchanged() -> None:
    cfg = make_config(candidates=128, steps=6, record=(3, 6), chunk=1024)
    a = gradient_ascent(bowl, WS, cfg, seed=3)
    b = gradient_ascent(bowl, WS, make_config(**{**cfg.model_dump(), "halving": ()}), seed=3)
    for step in (3, 6):
        np.testing.assert_array_equal(a.records[step].positions, b.records[step].positions)
    np.testing.assert_allclose(a.lrs, [0.05 * 0.8**k for k in range(6)], rtol=1e-12)
    assert a.evaluations == 128 * 7


def test_halving_survivors_match_a_restart_from_them() -> None:
    """Dropping rows keeps each survivor's Adam moments: a survivor moves exactly as it did without halving."""
    cfg_full = make_config(candidates=32, steps=5, record=(5,), chunk=1024)
    cfg_half = make_config(candidates=32, steps=5, record=(5,), chunk=1024, halving=(2,))
    full = gradient_ascent(bowl, WS, cfg_full, seed=1)
    half = gradient_ascent(bowl, WS, cfg_half, seed=1)
    # Candidates do not interact, so the best one ends at the same place either way.
    np.testing.assert_allclose(half.records[5].positions[0], full.records[5].positions[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "halving, message",
    [("0,2", "outside 1..7"), ("4,2", "strictly increasing"), ("2,8", "outside 1..7"), ("a,b", "comma-separated")],
)
def test_bad_halving_exits_2(smoke_grasp_model, single_dataset, halving, message) -> None:
    res = runner.invoke(app, ["optimize", "--model", str(smoke_grasp_model), "--data", str(single_dataset.path),
                              "--scenes", "0", "--steps", "8", "--record", "8", "--halving", halving])  # fmt: skip
    assert res.exit_code == 2 and message in res.output, res.output


# -- distinct top-k --------------------------------------------------------------------------
def test_nms_keeps_the_best_and_spreads_the_rest() -> None:
    x = torch.tensor([[0.0, 0, 0], [0.001, 0, 0], [0.02, 0, 0], [0.0205, 0, 0], [0.5, 0, 0]], dtype=torch.float64)
    s = torch.tensor([5.0, 4.9, 4.0, 3.9, 1.0])
    assert select(x, s, 3).tolist() == [0, 1, 2]  # radius 0: plain ranking
    assert select(x, s, 3, radius=0.01).tolist() == [0, 2, 4]
    assert select(x, s, 5, radius=0.01).tolist() == [0, 2, 4]  # only three distinct grasps exist
    picked = x[select(x, s, 3, radius=0.01)]
    assert float(torch.pdist(picked).min()) >= 0.01


def test_nms_top5_in_an_optimisation_are_at_least_r_apart() -> None:
    cfg = make_config(candidates=256, steps=6, record=(6,), chunk=1024, nms_mm=10.0)
    res = gradient_ascent(bowl, WS, cfg, seed=0)
    pos = torch.as_tensor(res.records[6].positions)
    assert pos.shape == (5, 3) and float(torch.pdist(pos).min()) >= 0.01 - 1e-12
    plain = gradient_ascent(bowl, WS, make_config(**{**cfg.model_dump(), "nms_mm": 0.0}), seed=0)
    np.testing.assert_array_equal(res.records[6].positions[0], plain.records[6].positions[0])  # same best


# -- sharded evaluation ----------------------------------------------------------------------
def test_torchrun_evaluate_matches_one_process_byte_for_byte(smoke_grasp_model, single_dataset, tmp_path) -> None:
    common = ["evaluate", "--model", str(smoke_grasp_model), "--data", str(single_dataset.path), "--preset", "smoke",
              "--candidates", "64", "--steps", "4", "--record", "2,4", "--device", "cpu", "--scenes", "0,1,2"]  # fmt: skip
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    one = tmp_path / "one"
    proc = subprocess.run([sys.executable, "-m", "graspnerf_cli", *common, "--out", str(one)],
                          capture_output=True, text=True, timeout=240, env=env)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().splitlines()[-1] == str(one)  # the last stdout line is the run folder
    # 4 ranks for 3 scenes: one rank is idle, says so, and the run is still the same.
    many = tmp_path / "many"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "4",
           "-m", "graspnerf_cli", *common, "--out", str(many)]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "rank 3 is idle" in proc.stderr
    assert (many / "results.jsonl").read_bytes() == (one / "results.jsonl").read_bytes()
    import json

    m = json.loads((many / "manifest.json").read_text())
    assert m["world_size"] == 4 and m["scenes"] == [0, 1, 2] and m["config"]["precision"] in ("fp32", "bf16")


def test_cpu_preset_halves_gradient_ascent_only_and_fits_short_runs() -> None:
    from graspnerf_cli.commands.options import optimiser_flags
    from graspnerf_cli.presets import resolve

    def _config(preset, config, override, **flags):  # what optimize's --preset/--config/--override/flags build
        return resolve("optimize", preset, config_file=config, overrides=override, **optimiser_flags(flags))

    kw = dict(views=3, candidates=None, record=None, lr=None, decay=None, seed=None)
    assert _config("cpu", None, [], method="gradient", steps=None, **kw).halving == (2, 4, 6, 8)
    assert _config("cpu", None, [], method="random", steps=None, **kw).halving == ()
    assert _config("cpu", None, [], method="cem", steps=None, **kw).halving == ()
    assert _config("cpu", None, [], method="gradient", steps=5, **{**kw, "record": "5"}).halving == (2, 4)
    assert _config("cpu", None, [], method="gradient", steps=None, halving="off", **kw).halving == ()
    assert _config("paper", None, [], method="gradient", steps=None, **kw).halving == ()
