"""`graspnerf heatmap`: the grid, the max over heights, and the Fig. 3 PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from grasp_fixtures import invoke, json_out

from graspnerf_cli.common.errors import UsageError
from graspnerf_cli.common.faces import DOWN
from graspnerf_cli.inference.heatmap import (
    HeatmapResult,
    evaluate_grid,
    evaluate_section,
    face_below,
    face_intervals,
    grid_axes,
    max_on_object,
    section_xs,
)
from graspnerf_cli.inference.load import encode_observations, load_grasp_model


def test_grid_axes_square_cells_inside_the_workspace():
    low, high = np.array([0.3, -0.2, 0.0]), np.array([0.7, 0.2, 0.12])
    xs, ys, zs = grid_axes(low, high, 20, "auto", 5)
    assert len(xs) == len(ys) == 20 and len(zs) == 5
    assert xs[0] == pytest.approx(0.31) and xs[-1] == pytest.approx(0.69)
    np.testing.assert_allclose(np.diff(xs), 0.02)
    assert zs[0] == 0.0 and zs[-1] == pytest.approx(0.12)
    xs, ys, zs = grid_axes(np.array([0, 0, 0.0]), np.array([0.4, 0.2, 0.1]), 8, 0.05, 5)
    assert (len(xs), len(ys)) == (8, 4) and zs.tolist() == [0.05]
    with pytest.raises(UsageError, match="outside the workspace"):
        grid_axes(low, high, 8, 0.5, 5)


def _encoded_scene(model_run, dataset):
    """The smoke model, scene 0's features and cameras, and the workspace: what the grid functions take."""
    model, _ = load_grasp_model(model_run, "cpu")
    scene = dataset[0]
    feats = encode_observations(model, scene.rgb, scene.intrinsics, scene.extrinsics)
    K, E = (torch.as_tensor(a, dtype=torch.float32) for a in (scene.intrinsics, scene.extrinsics))
    low, high = dataset.workspace
    return model, feats, K, E, low, high


def test_grid_values_are_the_3_view_objective_and_best_is_max_over_z(smoke_grasp_model, single_dataset):
    model, feats, K, E, low, high = _encoded_scene(smoke_grasp_model, single_dataset)
    res = evaluate_grid(model, feats, K, E, low, high, resolution=6, z="auto", z_levels=3, chunk=17)
    assert res.values.shape == (3, 6, 6) and res.views == 3
    np.testing.assert_allclose(res.best, res.values.max(0))
    # one cell, recomputed directly as Σ_i Θ(g, o_i)
    iz, iy, ix = 1, 2, 4
    x = torch.tensor([[res.xs[ix], res.ys[iy], res.zs[iz]]], dtype=torch.float32)
    d = torch.as_tensor(DOWN, dtype=torch.float32)[None]
    with torch.no_grad():
        direct = sum(
            model.theta(feats[i : i + 1], K[i : i + 1], E[i : i + 1], x[None], d[None])[0, 0] for i in range(3)
        )
    assert res.values[iz, iy, ix] == pytest.approx(float(direct), rel=1e-4, abs=1e-5)
    top = res.top_cells(4)
    assert top[0, 3] == res.best.max() and np.all(np.diff(top[:, 3]) <= 0)


def test_face_intervals_cut_squares_and_diamonds_exactly():
    square = np.array([[0.45, -0.02, 0.05], [0.5, -0.02, 0.05], [0.5, 0.03, 0.05], [0.45, 0.03, 0.05]])
    diamond = np.array([[0.6, 0.0, 0.03], [0.62, 0.02, 0.03], [0.6, 0.04, 0.03], [0.58, 0.02, 0.03]])
    cut = face_intervals([square, diamond], 0.01)
    assert cut == [pytest.approx((0.45, 0.5, 0.05)), pytest.approx((0.59, 0.61, 0.03))]  # |x - 0.6| <= y
    assert face_intervals([square, diamond], 0.05) == []  # the plane misses both
    assert face_intervals([diamond], 0.0) == []  # touching a corner is no segment
    assert face_below(cut, 0.47) == 0.05 and face_below(cut, 0.6) == 0.03 and face_below(cut, 0.55) is None
    stacked = [(0.4, 0.5, 0.02), (0.45, 0.55, 0.06)]
    assert face_below(stacked, 0.47) == 0.06  # the highest face at x is the one a grasp from above reaches


def test_section_is_the_grid_on_one_vertical_plane(smoke_grasp_model, single_dataset):
    model, feats, K, E, low, high = _encoded_scene(smoke_grasp_model, single_dataset)
    grid = evaluate_grid(model, feats, K, E, low, high, resolution=6, z="auto", z_levels=4)
    sec = evaluate_section(model, feats, K, E, low, high, grid.ys[2], grid.xs, z_levels=4, chunk=7)
    np.testing.assert_allclose(sec.zs, grid.zs)
    np.testing.assert_allclose(sec.values, grid.values[:, 2, :], rtol=1e-5, atol=1e-6)
    best = sec.maximum()
    assert best[3] == sec.values.max() and best[1] == grid.ys[2]
    xs = section_xs(low, high, float(low[0]) + 0.01, z_levels=97)
    assert xs[0] == low[0] and xs[-1] == pytest.approx(low[0] + 0.07)  # clipped to the workspace
    np.testing.assert_allclose(np.diff(xs), 0.00125, rtol=0.02)  # as fine as the z levels


def test_max_on_object_seen_from_above(single_dataset):
    scene = single_dataset[0]
    faces = [np.asarray(f, dtype=np.float64) for f in scene.top_face_polygons()]
    low, _ = single_dataset.workspace
    xs = np.array([scene.grasp_x[0], low[0]])
    ys = np.array([scene.grasp_x[1], low[1]])
    on = np.array([[1.0, 0.0], [0.0, 0.0]])  # [iy, ix]: the max at the demonstrated grasp
    off = np.array([[0.0, 0.0], [0.0, 1.0]])  # the max at the workspace corner
    for best, expected in ((on, True), (off, False)):
        res = HeatmapResult(xs, ys, np.array([0.0]), best[None], best, np.zeros_like(best), views=3)
        assert max_on_object(res, faces) is expected
    assert max_on_object(res, []) is False


def test_heatmap_cli_writes_one_png(smoke_grasp_model, single_dataset, tmp_path):
    import matplotlib.image as mpimg

    png = tmp_path / "fig3.png"
    res = invoke(
        "heatmap",
        "--model",
        smoke_grasp_model,
        "--data",
        single_dataset.path,
        "--scene",
        "1",
        "--resolution",
        "12",
        "--z-levels",
        "3",
        "--png",
        png,
        "--json",
    )
    assert res.exit_code == 0, res.output
    summary = json_out(res)
    assert summary["png"] == str(png) and summary["views"] == 3 and summary["grid"] == [12, 12, 3]
    img = mpimg.imread(png)
    assert img.ndim == 3 and img.shape[1] > 2 * img.shape[0]  # three panels side by side
    assert img[..., :3].std() > 0.05  # not blank
    low, high = single_dataset.workspace
    assert np.all(np.array(summary["max_x"]) >= low - 1e-9) and np.all(np.array(summary["max_x"]) <= high + 1e-9)
    # one view, one slice
    res = invoke(
        "heatmap",
        "--model",
        smoke_grasp_model,
        "--data",
        single_dataset.path,
        "--scene",
        "0",
        "--views",
        "1",
        "--z",
        "0.05",
        "--resolution",
        "8",
        "--png",
        tmp_path / "one.png",
        "--json",
    )
    assert res.exit_code == 0, res.output
    assert json_out(res)["views"] == 1 and json_out(res)["grid"][2] == 1


def test_heatmap_cli_section_names_the_height_above_the_face(smoke_grasp_model, single_dataset, tmp_path):
    import matplotlib.image as mpimg

    png = tmp_path / "fig3.png"
    args = ["heatmap", "--model", smoke_grasp_model, "--data", single_dataset.path, "--scene", "0"]
    res = invoke(*args, "--resolution", "8", "--z-levels", "3", "--png", png, "--section", "--json")
    assert res.exit_code == 0, res.output
    sec = json_out(res)["section"]
    assert sec["png"] == str(tmp_path / "fig3-section.png")
    img = mpimg.imread(sec["png"])
    assert img.ndim == 3 and img[..., :3].std() > 0.05
    low, high = single_dataset.workspace
    assert low[2] <= sec["max_x"][2] <= high[2] and sec["y"] == sec["max_x"][1]
    if sec["face_height"] is None:
        assert sec["height_above_face_mm"] is None
    else:
        assert sec["height_above_face_mm"] == pytest.approx((sec["max_x"][2] - sec["face_height"]) * 1000)
    res = invoke(*args, "--resolution", "8", "--z-levels", "3", "--png", tmp_path / "b.png", "--section")
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[-2:] == [str(tmp_path / "b-section.png"), str(tmp_path / "b.png")]
    assert "section y =" in res.stderr
    low, high = single_dataset.workspace
    x, y = float(low[0]) + 0.1, float(low[1]) + 0.05
    res = invoke(*args, "--resolution", "8", "--z-levels", "3", "--png", tmp_path / "c.png", "--section-at", f"{x},{y}",
                 "--json")  # fmt: skip
    assert res.exit_code == 0, res.output
    sec = json_out(res)["section"]
    assert sec["y"] == pytest.approx(y) and abs(sec["max_x"][0] - x) <= 0.06 + 1e-9
    for bad, msg in (("0.5", "not X,Y"), ("a,b", "not X,Y"), ("5,0", "outside the workspace")):
        res = invoke(*args, "--png", tmp_path / "d.png", "--section-at", bad)
        assert res.exit_code == 2 and msg in res.stderr, res.output
        assert not (tmp_path / "d.png").exists()  # refused before any figure


def test_heatmap_bad_input(smoke_grasp_model, single_dataset, tmp_path):
    args = ["heatmap", "--model", smoke_grasp_model, "--data", single_dataset.path, "--png", tmp_path / "x.png"]
    res = invoke(*args, "--scene", "99")
    assert res.exit_code == 2 and "out of range" in res.stderr
    res = invoke(*args, "--scene", "0", "--views", "2")
    assert res.exit_code == 2 and "--views" in res.stderr
    res = invoke(*args, "--scene", "0", "--z", "high")
    assert res.exit_code == 2 and "--z" in res.stderr
    res = invoke("heatmap", "--model", tmp_path / "none", "--data", single_dataset.path, "--scene", "0")
    assert res.exit_code == 2 and "does not exist" in res.stderr


def test_heatmap_figure_has_a_legend_in_every_panel_and_names_the_unit(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from graspnerf_cli.inference.heatmap import HeatmapResult, draw_figure

    closed = []
    monkeypatch.setattr(plt, "close", lambda fig=None: closed.append(fig))
    xs, ys = np.linspace(0.3, 0.7, 8), np.linspace(-0.2, 0.2, 8)
    best = np.random.default_rng(0).normal(size=(8, 8))
    res = HeatmapResult(xs, ys, np.array([0.05]), best[None], best, np.full_like(best, 0.05), views=3)
    face = np.array([[0.45, -0.02, 0.05], [0.5, -0.02, 0.05], [0.5, 0.03, 0.05], [0.45, 0.03, 0.05]])
    K = np.array([[100.0, 0, 40], [0, 100.0, 32], [0, 0, 1]])
    E = np.eye(4)
    E[:3, :3] = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]  # looking down
    E[2, 3] = 1.0
    draw_figure(tmp_path / "h.png", res, np.zeros((64, 80, 3), np.uint8), K, E, [face], face[0], "title")
    fig = closed[0]
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 3
    for ax in panels:
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("top face" in t for t in labels) and "demonstrated grasp" in labels
    bars = [ax.get_ylabel() for ax in fig.axes if ax.get_label() == "<colorbar>"]
    assert len(bars) == 2 and all("logit" in b for b in bars)
    assert "logits" in fig._suptitle.get_text()


def test_objective_label_names_how_the_views_are_combined():
    from graspnerf_cli.inference.heatmap import objective_label
    from graspnerf_cli.model import ModelConfig, VisionNeRF
    from graspnerf_cli.model.ensemble import GraspEnsemble
    from graspnerf_cli.model.grasp_head import GraspSuccessModel

    def model(conditioning):
        cfg = ModelConfig(vit_name="none", image_size=(64, 80), mlp_width=16, mlp_blocks=3, conditioning=conditioning)
        return GraspSuccessModel(VisionNeRF(cfg))

    assert objective_label(model("single"), 3) == "Σ over 3 view(s) of Θ(g, o_i)"
    assert objective_label(model("fused"), 3) == "Θ(g, {o_1..o_3})"
    ens = GraspEnsemble([model("fused"), model("fused")])
    assert objective_label(ens, 1) == "mean over 2 models of Θ(g, {o_1..o_1})"


def test_a_run_folder_called_model_is_titled_with_its_parent():
    from graspnerf_cli.inference.heatmap import _run_label

    assert _run_label(Path("runs/general/model")) == "general/model"
    assert _run_label(Path("runs/transfer-b3")) == "transfer-b3"
    assert _run_label(Path("model")) == "model"
