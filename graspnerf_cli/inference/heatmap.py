"""The paper's Fig. 3: Σ_i Θ(g, o_i) over a grid of the workspace, seen from above.

The grid is N cells along the longer x-y side of the workspace (square cells). For height:
``z="auto"`` evaluates ``z_levels`` heights spread over the workspace's z range and shows, per x-y
cell, the maximum over them (the height where a suction cup would best be placed); a number shows
that single slice. d is fixed to (0, 0, -1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..common.atomic import atomic_path
from ..common.errors import UsageError
from ..model.ensemble import GraspEnsemble
from ..model.grasp_head import GraspSuccessModel
from ..sim.cameras import project_points
from ..training.candidates import DOWN, point_in_quads


@dataclass
class HeatmapResult:
    xs: np.ndarray  # (nx,) cell centres, m
    ys: np.ndarray  # (ny,)
    zs: np.ndarray  # (nz,) heights evaluated
    values: np.ndarray  # (nz, ny, nx) Σ_i Θ
    best: np.ndarray  # (ny, nx) max over z
    best_z: np.ndarray  # (ny, nx) the height of that max
    views: int
    objective: str = "Σ Θ"  # what ``values`` is, for the figure's labels (objective_label)

    def top_cells(self, k: int) -> np.ndarray:
        """(k, 4): x, y, z, value of the k highest cells of ``best``, highest first."""
        flat = self.best.ravel()
        k = min(k, flat.size)
        idx = np.argsort(-flat)[:k]
        iy, ix = np.unravel_index(idx, self.best.shape)
        return np.stack([self.xs[ix], self.ys[iy], self.best_z[iy, ix], flat[idx]], axis=1)


def grid_axes(low: np.ndarray, high: np.ndarray, resolution: int, z: str | float, z_levels: int):
    """Cell centres along x, y (square cells, ``resolution`` along the longer side) and heights."""
    ext = high[:2] - low[:2]
    cell = float(ext.max()) / resolution
    nx, ny = max(1, round(ext[0] / cell)), max(1, round(ext[1] / cell))
    xs = low[0] + (np.arange(nx) + 0.5) * ext[0] / nx
    ys = low[1] + (np.arange(ny) + 0.5) * ext[1] / ny
    if z == "auto":
        zs = np.linspace(low[2], high[2], z_levels)
    else:
        zv = float(z)
        if not low[2] <= zv <= high[2]:
            raise UsageError(f"--z {zv} is outside the workspace z range [{low[2]:.3f}, {high[2]:.3f}]")
        zs = np.array([zv])
    return xs, ys, zs


@torch.no_grad()
def evaluate_grid(
    model: GraspSuccessModel,
    feats: torch.Tensor,
    K: torch.Tensor,
    E: torch.Tensor,
    low: np.ndarray,
    high: np.ndarray,
    *,
    resolution: int = 64,
    z: str | float = "auto",
    z_levels: int = 16,
    chunk: int = 8192,
) -> HeatmapResult:
    """Σ over the V views in feats (V, C, h, w) of Θ on the grid; K (V, 3, 3), E (V, 4, 4)."""
    xs, ys, zs = grid_axes(np.asarray(low), np.asarray(high), resolution, z, z_levels)
    gz, gy, gx = np.meshgrid(zs, ys, xs, indexing="ij")
    pts = np.stack([gx, gy, gz], axis=-1).reshape(-1, 3)
    dtype = feats.dtype
    out = np.empty(len(pts), dtype=np.float64)
    for start in range(0, len(pts), chunk):
        x = torch.as_tensor(pts[start : start + chunk], dtype=dtype, device=feats.device)
        d = torch.as_tensor(DOWN, dtype=dtype, device=feats.device).expand_as(x)
        out[start : start + chunk] = model.objective(feats, K, E, x, d).double().cpu().numpy()
    values = out.reshape(len(zs), len(ys), len(xs))
    arg = values.argmax(0)
    best = np.take_along_axis(values, arg[None], 0)[0]
    views = int(feats.shape[0])
    return HeatmapResult(xs, ys, zs, values, best, zs[arg], views=views, objective=objective_label(model, views))


def objective_label(model: GraspSuccessModel | GraspEnsemble, views: int) -> str:
    """How the objective combines the views: Σ_i Θ(g, o_i) for single-view conditioning, one
    Θ(g, {o_1..o_V}) for a fused model, and the mean over an ensemble's members."""
    if isinstance(model, GraspEnsemble):
        return f"mean over {len(model.members)} models of {objective_label(model.members[0], views)}"
    return f"Θ(g, {{o_1..o_{views}}})" if model.fused else f"Σ over {views} view(s) of Θ(g, o_i)"


def max_on_object(result: HeatmapResult, faces: list[np.ndarray]) -> bool:
    """Whether the highest cell lies, seen from above, on one of the top faces (each (4, 3))."""
    if not faces:
        return False
    top = result.top_cells(1)[:, :3]
    return bool(point_in_quads(top, np.stack(faces), check_height=False)[0])


THETA_UNIT = "logit units"
THETA_NOTE = "Θ sums Ψ's logits at 4 points along d: dimensionless, higher = likelier success"


def draw_figure(
    path: Path,
    result: HeatmapResult,
    rgb: np.ndarray,
    K: np.ndarray,
    E: np.ndarray,
    faces: list[np.ndarray],
    grasp_x: np.ndarray | None,
    title: str,
    top_k: int = 20,
) -> None:
    """One PNG, three panels: the scene (front camera, top faces outlined), the heat map seen from
    above, and the ``top_k`` highest cells; the true top faces and the demonstrated grasp are drawn,
    and named in a legend, in every panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon

    fig, axes = plt.subplots(1, 3, figsize=(17, 5.8), gridspec_kw={"width_ratios": [1.25, 1, 1]})
    ax0, ax1, ax2 = axes
    grasp_mark = {"marker": "X", "s": 110, "c": "magenta", "edgecolors": "black", "linewidths": 0.8, "zorder": 5}
    ax0.imshow(rgb)
    for quad in faces:
        uv = project_points(np.asarray(quad, dtype=np.float64), K, E)
        ax0.add_patch(Polygon(uv, closed=True, fill=False, edgecolor="cyan", linewidth=1.2))
    handles0 = [Line2D([], [], color="cyan", lw=2, label="top face (ground truth)")]
    if grasp_x is not None:
        uv = project_points(np.asarray(grasp_x, dtype=np.float64)[None], K, E)[0]
        ax0.scatter([uv[0]], [uv[1]], **grasp_mark)
        handles0.append(
            Line2D([], [], marker="X", ms=10, mfc="magenta", mec="black", ls="none", label="demonstrated grasp")
        )
    ax0.legend(handles=handles0, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, fontsize=8, frameon=False)
    ax0.set_title("scene (front camera image)")
    ax0.set_axis_off()

    # Top views are drawn as the front camera sees the table (it looks from +x towards the robot):
    # y grows to the right and x grows downwards, so the three panels line up.
    dx = (result.xs[1] - result.xs[0]) if len(result.xs) > 1 else 0.01
    dy = (result.ys[1] - result.ys[0]) if len(result.ys) > 1 else 0.01
    extent = (result.ys[0] - dy / 2, result.ys[-1] + dy / 2, result.xs[-1] + dx / 2, result.xs[0] - dx / 2)
    im = ax1.imshow(result.best.T, origin="upper", extent=extent, cmap="viridis", aspect="equal")
    fig.colorbar(im, ax=ax1, fraction=0.046, pad=0.04, label=f"{result.objective} ({THETA_UNIT})")
    zdesc = f"max over {len(result.zs)} heights per cell" if len(result.zs) > 1 else f"slice z = {result.zs[0]:.3f} m"
    ax1.set_title(f"the objective seen from above ({zdesc})")

    top = result.top_cells(top_k)
    ax2.set_facecolor("#f2f2f2")
    sc = ax2.scatter(top[:, 1], top[:, 0], c=top[:, 3], cmap="viridis", s=40, marker="s", edgecolors="none")
    ax2.scatter(top[:1, 1], top[:1, 0], marker="*", s=260, c="red", edgecolors="black", zorder=6)
    fig.colorbar(sc, ax=ax2, fraction=0.046, pad=0.04, label=f"the objective ({THETA_UNIT})")
    ax2.set_xlim(extent[0], extent[1])
    ax2.set_ylim(extent[2], extent[3])
    ax2.set_aspect("equal")
    hit = "on an object" if max_on_object(result, faces) else "NOT on an object"
    ax2.set_title(f"the {len(top)} highest cells (maximum {hit})")

    for ax in (ax1, ax2):
        edge = "white" if ax is ax1 else "black"
        for quad in faces:
            yx = np.asarray(quad)[:, [1, 0]]
            ax.add_patch(Polygon(yx, closed=True, fill=False, edgecolor=edge, linewidth=1.4))
        handles = [Line2D([], [], color=edge, lw=2, label="top face (ground truth)")]
        if grasp_x is not None:
            ax.scatter([grasp_x[1]], [grasp_x[0]], **grasp_mark)
            handles.append(
                Line2D([], [], marker="X", ms=10, mfc="magenta", mec="black", ls="none", label="demonstrated grasp")
            )
        if ax is ax2:
            handles += [
                Line2D([], [], marker="s", ms=7, color="tab:green", ls="none", label=f"top {len(top)} cells"),
                Line2D([], [], marker="*", ms=14, mfc="red", mec="black", ls="none", label="maximum"),
            ]
        if ax is ax1:  # white outlines on the map; grey in the legend below it, so they show on white
            handles[0] = Line2D([], [], color="0.6", lw=2, label="top face (ground truth; white on the map)")
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=8, frameon=False)
        ax.set_xlabel("y (m)")
        ax.set_ylabel("x (m, away from the robot)")
    fig.suptitle(f"{title}\n{THETA_NOTE}")
    fig.tight_layout()
    with atomic_path(Path(path)) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def heatmap_summary(result: HeatmapResult, faces: list[np.ndarray]) -> dict[str, Any]:
    top = result.top_cells(1)[0]
    return {
        "views": result.views,
        "grid": [len(result.xs), len(result.ys), len(result.zs)],
        "max_x": top[:3].tolist(),
        "max_value": float(top[3]),
        "max_on_object": max_on_object(result, faces),
    }


def render_heatmap(
    model_run: Path,
    data: str,
    scene_index: int,
    *,
    views: int = 3,
    png: Path | None = None,
    resolution: int = 64,
    z: str | float = "auto",
    z_levels: int = 16,
    device: str = "auto",
) -> dict[str, Any]:
    """Load a grasp model, evaluate Σ_i Θ over the workspace for one scene and write the figure."""
    from ..common.torch_utils import pick_device
    from ..data import open_dataset
    from .load import encode_observations, load_grasp_model

    dev = pick_device(device)
    model, manifest = load_grasp_model(Path(model_run), dev)
    if not isinstance(model, GraspSuccessModel | GraspEnsemble):
        raise UsageError(
            f"{model_run} is a Transporter pick model: heatmap draws Θ of a NeRF grasp model",
            hint="pass a `graspnerf transfer` run",
        )
    with open_dataset(data) as ds:
        if len(ds) == 0:
            raise UsageError(f"dataset {ds.ref} is empty", hint="generate scenes with `graspnerf gen-scenes`")
        if not 0 <= scene_index < len(ds):
            raise UsageError(f"--scene {scene_index} is out of range: {ds.ref} has {len(ds)} scenes")
        sc = ds[scene_index]
        low, high = (np.asarray(a, dtype=np.float64) for a in ds.workspace)
        ref = ds.ref
    cams = list(range(views))
    feats = encode_observations(model, sc.rgb[cams], sc.intrinsics[cams], sc.extrinsics[cams])
    K = torch.as_tensor(sc.intrinsics[cams], dtype=feats.dtype, device=dev)
    E = torch.as_tensor(sc.extrinsics[cams], dtype=feats.dtype, device=dev)
    result = evaluate_grid(model, feats, K, E, low, high, resolution=resolution, z=z, z_levels=z_levels)
    faces = [np.asarray(f, dtype=np.float64) for f in sc.top_face_polygons()]
    grasp = np.asarray(sc.grasp_x, dtype=np.float64) if int(sc.grasp_object) >= 0 else None
    out = Path(png) if png is not None else Path(f"heatmap-{ref.replace('@', '-')}-scene{scene_index}.png")
    if isinstance(model, GraspEnsemble):
        backbone = "one per member"
    else:
        backbone = Path(manifest.backbone.path).name if manifest.backbone else "none"
    title = (
        f"{ref} scene {scene_index}: {result.objective}, d = (0, 0, -1); "
        f"model {Path(model_run).name} (backbone: {backbone})"
    )
    draw_figure(out, result, sc.rgb[0], sc.intrinsics[0], sc.extrinsics[0], faces, grasp, title)
    return {"png": str(out), "scene": scene_index, "data": ref, **heatmap_summary(result, faces)}
