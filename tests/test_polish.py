"""The polish after the last step (`--polish-mm`): a line search of Θ along d through the best candidates."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from graspnerf_cli.cli import app
from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.grasping import make_config
from graspnerf_cli.grasping.search.optimize import gradient_ascent, polish
from graspnerf_cli.grasping.search.search_space import Box
from graspnerf_cli.presets import resolve

runner = CliRunner()
WORKSPACE = (np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12]))
PEAK = torch.tensor([0.52, 0.05, 0.05], dtype=torch.float64)


def ridge(x: torch.Tensor) -> torch.Tensor:
    """Broad across, sharp along z (as Θ is about a top face): its maximum is PEAK."""
    p = PEAK.to(x.dtype)
    return -((x[:, :2] - p[:2]) ** 2).sum(-1) / 0.05**2 - ((x[:, 2] - p[2]) / 0.002) ** 2


def test_polish_moves_the_best_to_the_line_maximum_and_leaves_the_rest() -> None:
    cfg = make_config(candidates=8, polish_mm=4.0, polish_step_mm=0.25, polish_top=3)
    x = PEAK.repeat(5, 1)
    x[:, 2] += torch.tensor([0.0013, -0.0021, 0.010, 0.030, 0.0], dtype=x.dtype)  # 1.3, 2.1, 10 and 30 mm off
    s = ridge(x)
    s[4] = -torch.inf  # dropped by halving
    new_x, new_s = polish(ridge, Box.of(WORKSPACE, dtype=torch.float64), x, s, cfg)
    dz = (new_x[:, 2] - PEAK[2]).numpy()
    assert abs(dz[0]) <= 0.125e-3 + 1e-12 and abs(dz[1]) <= 0.125e-3 + 1e-12  # within half the 0.25 mm spacing
    np.testing.assert_allclose(dz[2], 0.006, atol=1e-12)  # out of reach: the line's end nearest the peak, 4 mm on
    assert torch.equal(new_x[3:], x[3:]) and torch.equal(new_s[3:], s[3:])  # not polished
    np.testing.assert_allclose(new_x[:3, :2], x[:3, :2])  # only along d
    assert torch.all(new_s[:3] >= s[:3]) and torch.allclose(new_s[:3], ridge(new_x[:3]))
    assert torch.equal(x[0, 2], PEAK[2] + 0.0013)  # the inputs are not modified


def test_polish_in_gradient_ascent_refines_only_the_last_record() -> None:
    base = make_config(candidates=64, chunk=1024, seed=1)
    plain = gradient_ascent(ridge, WORKSPACE, base)
    cfg = make_config(**{**base.model_dump(), "polish_mm": 4.0})
    pol = gradient_ascent(ridge, WORKSPACE, cfg)
    for step in (8, 12):  # the search itself is unchanged
        np.testing.assert_array_equal(pol.records[step].positions, plain.records[step].positions)
    err = lambda r: np.abs(r.records[16].positions[:, 2] - PEAK[2].item())  # noqa: E731
    assert err(pol)[0] <= 0.125e-3 + 1e-9 < err(plain)[0]
    assert np.all(pol.records[16].scores >= plain.records[16].scores - 1e-12)  # each of the five rose or stayed
    np.testing.assert_allclose(pol.trajectory[-1], pol.records[16].positions)  # the paths end where polished
    assert pol.evaluations == cfg.evaluations == plain.evaluations + 5 * 33


def test_polish_is_gradient_ascent_only_and_bounded() -> None:
    with pytest.raises(UsageError, match="--polish-mm.*gradient only"):
        make_config(method="random", polish_mm=4.0)
    with pytest.raises(UsageError, match="widen polish_step_mm"):
        make_config(polish_mm=100.0, polish_step_mm=0.01)
    assert make_config(polish_mm=0.0).polish_points == 0 and make_config(polish_mm=2.0).polish_points == 17
    # The cpu preset polishes gradient ascent; not the baselines that share its budget, nor the paper.
    assert resolve("optimize", "cpu").polish_mm == 4.0 == resolve("optimize", "quick").polish_mm
    assert resolve("optimize", "cpu", method="random").polish_mm == 0.0
    assert resolve("optimize", "cpu", method="cem").polish_mm == 0.0
    assert resolve("optimize", "paper").polish_mm == 0.0
    assert resolve("optimize", "cpu", polish_mm=0.0).polish_mm == 0.0  # --polish-mm 0 turns it off


def test_polish_for_the_random_baseline_exits_2(smoke_grasp_model, single_dataset) -> None:
    res = runner.invoke(app, ["evaluate", "--model", str(smoke_grasp_model), "--data", str(single_dataset.path),
                              "--method", "random", "--polish-mm", "4", "--preset", "smoke"])  # fmt: skip
    assert res.exit_code == 2 and "gradient only" in res.output, res.output


def test_polish_with_nms_refines_the_distinct_grasps_the_record_keeps() -> None:
    cfg = make_config(candidates=8, polish_mm=4.0, polish_top=2, nms_mm=10.0)
    x = PEAK.repeat(3, 1)
    x[:, 2] += torch.tensor([0.001, 0.0012, 0.0015], dtype=x.dtype)
    x[1, 0] += 0.001  # 1 mm beside the best: suppressed within 10 mm
    x[2, 0] += 0.02  # 2 cm away: the second distinct grasp
    new_x, _ = polish(ridge, Box.of(WORKSPACE, dtype=torch.float64), x, ridge(x), cfg, radius=0.01)
    moved = (new_x != x).any(dim=1).tolist()
    assert moved == [True, False, True]


def test_evaluate_with_the_polish_on_a_real_model_says_so(smoke_grasp_model, single_dataset, tmp_path) -> None:
    args = ["evaluate", "--model", str(smoke_grasp_model), "--data", str(single_dataset.path), "--preset", "smoke",
            "--scenes", "0", "--candidates", "64", "--out", str(tmp_path / "ev")]  # fmt: skip
    res = runner.invoke(app, [*args, "--polish-mm", "2"])
    assert res.exit_code == 0, res.output
    assert "step  16, polished ±2 mm along d:" in res.output and "step  12:" in res.output
    doc = json.loads((tmp_path / "ev" / "manifest.json").read_text())
    assert doc["config"]["polish_mm"] == 2.0
    # 64 candidates for 17 evaluations each, then 5 lines of 17 points.
    assert doc["summary"]["theta_evaluations_per_scene"] == 64 * 17 + 5 * 17
