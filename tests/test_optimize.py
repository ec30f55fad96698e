"""Gradient ascent, CEM and the random baseline on analytic objectives with known maxima."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.grasping import OptimizeConfig, make_config
from graspnerf_cli.grasping.evaluation.metrics import translation_error
from graspnerf_cli.grasping.search.baselines import cross_entropy_method, random_best
from graspnerf_cli.grasping.search.methods import run_method
from graspnerf_cli.grasping.search.optimize import gradient_ascent

WORKSPACE = (np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12]))
CENTRE = torch.tensor([0.52, 0.05, 0.05])  # centre of a 4 cm square top face at 5 cm
FACE = np.array([[0.50, 0.03, 0.05], [0.54, 0.03, 0.05], [0.54, 0.07, 0.05], [0.50, 0.07, 0.05]])


def bump(centre: torch.Tensor = CENTRE, width: float = 0.05):
    """A smooth Gaussian bump with its maximum at ``centre``: (N, 3) -> (N,)."""

    def f(x: torch.Tensor) -> torch.Tensor:
        return torch.exp(-((x - centre.to(x.dtype)) ** 2).sum(-1) / (2 * width**2))

    return f


def small(**kw) -> OptimizeConfig:
    return OptimizeConfig(candidates=kw.pop("candidates", 1024), **kw)


def test_gradient_ascent_converges_onto_the_bump() -> None:
    cfg = small()
    res = gradient_ascent(bump(), WORKSPACE, cfg)
    best = res.records[16].positions[0]
    assert np.linalg.norm(best - CENTRE.numpy()) < 2e-3
    # The optimisation beats the best initial candidate, measured with the real metric.
    rnd = random_best(bump(), WORKSPACE, cfg)
    assert (
        translation_error(best[None], FACE[None])[0] < translation_error(rnd.records[16].positions[:1], FACE[None])[0]
    )


def test_lr_schedule_and_steps() -> None:
    res = gradient_ascent(bump(), WORKSPACE, small(candidates=64))
    np.testing.assert_allclose(res.lrs, [0.05 * 0.8**k for k in range(16)], rtol=1e-12)
    res = gradient_ascent(bump(), WORKSPACE, small(candidates=64, steps=5, record=(5,), lr=0.1, decay=0.5))
    np.testing.assert_allclose(res.lrs, [0.1 * 0.5**k for k in range(5)], rtol=1e-12)


def test_clamped_to_the_workspace() -> None:
    above = torch.tensor([0.9, 0.0, 0.5])  # maximum outside the box, beyond high x and high z
    res = gradient_ascent(bump(above, width=0.3), WORKSPACE, small())
    low, high = WORKSPACE
    for rec in res.records.values():
        assert np.all(rec.positions >= low - 1e-7) and np.all(rec.positions <= high + 1e-7)
    assert np.all(res.trajectory >= low - 1e-7) and np.all(res.trajectory <= high + 1e-7)
    np.testing.assert_allclose(res.records[16].positions[0, [0, 2]], [0.7, 0.12], atol=1e-6)


def test_top_five_recorded_at_the_right_steps() -> None:
    f = bump()
    res = gradient_ascent(f, WORKSPACE, small(record=(0, 8, 12, 16)))
    assert sorted(res.records) == [0, 8, 12, 16]
    for rec in res.records.values():
        assert rec.positions.shape == (5, 3) and rec.scores.shape == (5,)
        assert np.all(np.diff(rec.scores) <= 0)  # best first
        np.testing.assert_allclose(rec.scores, f(torch.tensor(rec.positions)).numpy(), rtol=1e-5)
    # The record after step 8 is what an 8-step run ends with; step 0 is the random baseline.
    short = gradient_ascent(f, WORKSPACE, small(steps=8, record=(8,)))
    np.testing.assert_allclose(short.records[8].positions, res.records[8].positions)
    rnd = random_best(f, WORKSPACE, small())
    np.testing.assert_allclose(rnd.records[16].positions, res.records[0].positions)
    # Progress: the best score never gets worse on this concave-near-the-top bump.
    assert res.records[16].scores[0] >= res.records[8].scores[0] >= res.records[0].scores[0]


def test_trajectories_of_the_final_top_five() -> None:
    res = gradient_ascent(bump(), WORKSPACE, small())
    assert res.trajectory.shape == (17, 5, 3) and res.trajectory_scores.shape == (17, 5)
    np.testing.assert_allclose(res.trajectory[-1], res.records[16].positions)
    np.testing.assert_allclose(res.trajectory_scores[-1], res.records[16].scores)
    # Each trajectory starts at one of the uniform initial candidates.
    d = np.linalg.norm(res.initial[None] - res.trajectory[0][:, None], axis=-1).min(axis=1)
    assert np.all(d < 1e-7)


def test_equal_theta_budget_for_gradient_and_cem() -> None:
    cfg = small(candidates=500, steps=7, record=(3, 7))
    calls = {"gradient": 0, "cem": 0}

    def counted(name):
        f = bump()

        def g(x):
            calls[name] += x.shape[0]
            return f(x)

        return g

    g = gradient_ascent(counted("gradient"), WORKSPACE, cfg)
    c = cross_entropy_method(counted("cem"), WORKSPACE, cfg)
    assert calls["gradient"] == calls["cem"] == g.evaluations == c.evaluations == cfg.evaluations == 500 * 8
    assert sorted(c.records) == [3, 7]


def test_cem_finds_the_bump_and_never_leaves_the_box() -> None:
    res = cross_entropy_method(bump(), WORKSPACE, small())
    assert np.linalg.norm(res.records[16].positions[0] - CENTRE.numpy()) < 3e-3
    assert res.records[16].scores[0] >= res.records[8].scores[0]
    low, high = WORKSPACE
    assert np.all(res.records[16].positions >= low) and np.all(res.records[16].positions <= high)


def test_random_baseline_makes_no_steps() -> None:
    cfg = small(candidates=300)
    res = random_best(bump(), WORKSPACE, cfg)
    assert res.steps_taken == 0 and res.evaluations == 300 and res.trajectory is None
    assert set(res.records) == {8, 12, 16}
    best = res.records[8].positions
    d = np.linalg.norm(res.initial[None] - best[:, None], axis=-1).min(axis=1)
    assert np.all(d < 1e-7)  # the top five are initial candidates, unmoved


def test_run_method_dispatch_and_seed() -> None:
    a = run_method(bump(), WORKSPACE, small(method="cem", candidates=200), seed=3)
    b = run_method(bump(), WORKSPACE, small(method="cem", candidates=200), seed=3)
    c = run_method(bump(), WORKSPACE, small(method="cem", candidates=200), seed=4)
    assert a.method == "cem"
    np.testing.assert_array_equal(a.records[16].positions, b.records[16].positions)
    assert not np.array_equal(a.records[8].positions, c.records[8].positions)


def test_chunking_does_not_change_the_result() -> None:
    a = gradient_ascent(bump(), WORKSPACE, small(candidates=600, chunk=600))
    b = gradient_ascent(bump(), WORKSPACE, small(candidates=600, chunk=128))
    np.testing.assert_allclose(a.trajectory, b.trajectory, atol=1e-6)


@pytest.mark.parametrize(
    ("kw", "flag"),
    [
        ({"candidates": 0}, "--candidates"),
        ({"record": (8, 20)}, "--record"),
        ({"record": (12, 8)}, "--record"),
        ({"lr": -1.0}, "--lr"),
        ({"steps": -1}, "--steps"),
    ],
)
def test_bad_config_is_a_usage_error_naming_the_flag(kw, flag) -> None:
    with pytest.raises(UsageError, match=flag):
        make_config(**kw)
