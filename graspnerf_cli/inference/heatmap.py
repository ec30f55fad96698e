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

from ..common.errors import UsageError
from ..common.faces import DOWN, point_in_quads
from ..common.outputs import check_output_file, output_path
from ..model.ensemble import GraspEnsemble
from ..model.grasp_head import GraspSuccessModel
from ..sim.cameras import project_points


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
    values = _objective_at(model, feats, K, E, pts, chunk).reshape(len(zs), len(ys), len(xs))
    arg = values.argmax(0)
    best = np.take_along_axis(values, arg[None], 0)[0]
    views = int(feats.shape[0])
    return HeatmapResult(xs, ys, zs, values, best, zs[arg], views=views, objective=objective_label(model, views))


@torch.no_grad()
def _objective_at(
    model, feats: torch.Tensor, K: torch.Tensor, E: torch.Tensor, pts: np.ndarray, chunk: int
) -> np.ndarray:
    """The objective at world points pts (N, 3), d = DOWN, in chunks -> (N,) float64."""
    dtype = feats.dtype
    out = np.empty(len(pts), dtype=np.float64)
    for start in range(0, len(pts), chunk):
        x = torch.as_tensor(pts[start : start + chunk], dtype=dtype, device=feats.device)
        d = torch.as_tensor(DOWN, dtype=dtype, device=feats.device).expand_as(x)
        out[start : start + chunk] = model.objective(feats, K, E, x, d).double().cpu().numpy()
    return out


def _save_png(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with output_path(Path(path), "--png") as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


SECTION_Z_LEVELS = 97  # 1.25 mm apart over the default 12 cm workspace height: finer than a face's error
SECTION_HALF_WIDTH = 0.06  # metres either side of the maximum: an object and its neighbours
SECTION_WINDOW = 12.0  # logit units below the maximum that the section's colours span


@dataclass
class SectionResult:
    """The objective on the vertical plane y = ``y``: where along d it peaks, object by object."""

    xs: np.ndarray  # (nx,) m
    zs: np.ndarray  # (nz,) m
    y: float
    values: np.ndarray  # (nz, nx)

    def maximum(self) -> np.ndarray:
        """(4,): x, y, z, value of the section's highest cell."""
        iz, ix = np.unravel_index(int(np.argmax(self.values)), self.values.shape)
        return np.array([self.xs[ix], self.y, self.zs[iz], self.values[iz, ix]])


def section_xs(low, high, x: float, z_levels: int = SECTION_Z_LEVELS) -> np.ndarray:
    """x positions SECTION_HALF_WIDTH either side of ``x`` (inside the workspace), spaced as the z levels."""
    step = (float(high[2]) - float(low[2])) / max(z_levels - 1, 1)
    x0, x1 = max(float(low[0]), x - SECTION_HALF_WIDTH), min(float(high[0]), x + SECTION_HALF_WIDTH)
    return np.linspace(x0, x1, max(2, round((x1 - x0) / step) + 1))


def evaluate_section(model, feats, K, E, low, high, y: float, xs: np.ndarray, *, z_levels: int = SECTION_Z_LEVELS,
                     chunk: int = 8192) -> SectionResult:  # fmt: skip
    """The objective on the x-z plane at ``z_levels`` heights over the workspace, at ``xs`` and ``y``."""
    zs = np.linspace(float(low[2]), float(high[2]), z_levels)
    gz, gx = np.meshgrid(zs, xs, indexing="ij")
    pts = np.stack([gx, np.full_like(gx, y), gz], axis=-1).reshape(-1, 3)
    values = _objective_at(model, feats, K, E, pts, chunk).reshape(len(zs), len(xs))
    return SectionResult(np.asarray(xs, dtype=np.float64), zs, float(y), values)


def face_intervals(faces: list[np.ndarray], y: float) -> list[tuple[float, float, float]]:
    """Where the plane y = ``y`` cuts each convex top face (4, 3): (x_min, x_max, height) per face it
    crosses, so a section can draw the faces as the segments a grasp should land on."""
    out = []
    for quad in faces:
        q = np.asarray(quad, dtype=np.float64)
        a, b = q, np.roll(q, -1, axis=0)
        xs = []
        for (xa, ya, _), (xb, yb, _) in zip(a, b, strict=True):
            if (ya - y) * (yb - y) <= 0 and ya != yb:
                xs.append(xa + (y - ya) / (yb - ya) * (xb - xa))
            elif ya == yb == y:
                xs += [xa, xb]
        if len(xs) >= 2 and max(xs) > min(xs):
            out.append((float(min(xs)), float(max(xs)), float(q[:, 2].mean())))
    return out


def face_below(intervals: list[tuple[float, float, float]], x: float) -> float | None:
    """The height of the highest cut face at ``x`` (None: no face there): what a grasp at x should reach."""
    heights = [z for x0, x1, z in intervals if x0 <= x <= x1]
    return max(heights) if heights else None


def _run_label(path: Path) -> str:
    """A run folder's name for a title; a folder called ``model`` (``--out runs/x/model``) is named with its parent."""
    return f"{path.parent.name}/{path.name}" if path.name == "model" and path.parent.name else path.name


def draw_section(path: Path, section: SectionResult, intervals, title: str, objective: str, where: str) -> None:
    """One PNG: the objective on the x-z plane, the cut top faces as white segments, its maximum."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(8, 6.5))
    dx = (section.xs[1] - section.xs[0]) if len(section.xs) > 1 else 0.01
    dz = (section.zs[1] - section.zs[0]) if len(section.zs) > 1 else 0.01
    extent = (section.xs[0] - dx / 2, section.xs[-1] + dx / 2, section.zs[0] - dz / 2, section.zs[-1] + dz / 2)
    v = section.values
    floor = v.max() - SECTION_WINDOW  # far-away negatives would otherwise take the whole colour range
    im = ax.imshow(np.maximum(v, floor), origin="lower", extent=extent, aspect="equal", cmap="viridis")
    fig.colorbar(im, ax=ax, label=f"{objective}\n({THETA_UNIT}; lower values drawn as max − {SECTION_WINDOW:g})")
    for x0, x1, z in intervals:
        x0, x1 = max(x0, extent[0]), min(x1, extent[1])
        if x1 > x0:
            ax.plot([x0, x1], [z, z], color="white", lw=2.5)
    best = section.maximum()
    ax.scatter([best[0]], [best[2]], marker="*", s=260, c="red", edgecolors="black", zorder=6)
    handles = [
        Line2D([], [], color="white", lw=3, label="top face cut by the plane (ground truth)"),
        Line2D([], [], marker="*", ms=14, mfc="red", mec="black", ls="none", label="maximum in the plane"),
    ]
    leg = ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8)
    leg.get_frame().set_facecolor("0.75")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("x (m, away from the robot)")
    ax.set_ylabel("height z (m)")
    fig.suptitle(f"{title}\n{where}", fontsize=10)
    _save_png(fig, path)


def section_summary(section: SectionResult, intervals) -> dict[str, Any]:
    best = section.maximum()
    face = face_below(intervals, float(best[0]))
    return {
        "y": section.y,
        "max_x": best[:3].tolist(),
        "max_value": float(best[3]),
        "face_height": face,
        "height_above_face_mm": None if face is None else float((best[2] - face) * 1000.0),
    }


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
    _draw_scene_panel(ax0, rgb, K, E, faces, grasp_x)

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
            ax.scatter([grasp_x[1]], [grasp_x[0]], **GRASP_MARK)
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
    _save_png(fig, path)


GRASP_MARK = {"marker": "X", "s": 110, "c": "magenta", "edgecolors": "black", "linewidths": 0.8, "zorder": 5}


def _draw_scene_panel(
    ax: Any, rgb: np.ndarray, K: np.ndarray, E: np.ndarray, faces: list[np.ndarray], grasp_x: np.ndarray | None
) -> None:
    """The front camera's image with the top faces outlined and the demonstrated grasp, and their legend."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon

    ax.imshow(rgb)
    for quad in faces:
        uv = project_points(np.asarray(quad, dtype=np.float64), K, E)
        ax.add_patch(Polygon(uv, closed=True, fill=False, edgecolor="cyan", linewidth=1.2))
    handles = [Line2D([], [], color="cyan", lw=2, label="top face (ground truth)")]
    if grasp_x is not None:
        uv = project_points(np.asarray(grasp_x, dtype=np.float64)[None], K, E)[0]
        ax.scatter([uv[0]], [uv[1]], **GRASP_MARK)
        handles.append(
            Line2D([], [], marker="X", ms=10, mfc="magenta", mec="black", ls="none", label="demonstrated grasp")
        )
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2, fontsize=8, frameon=False)
    ax.set_title("scene (front camera image)")
    ax.set_axis_off()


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
    section: bool = False,
    section_at: tuple[float, float] | None = None,
    device: str = "auto",
) -> dict[str, Any]:
    """Load a grasp model, evaluate Σ_i Θ over the workspace for one scene and write the figure;
    ``section`` also draws the objective on the vertical plane through its maximum (PNG-section.png),
    or with ``section_at`` (x, y) on the plane y = y, centred on x (e.g. an evaluated best candidate)."""
    from ..common.torch_utils import pick_device
    from ..data import open_dataset
    from .load import encode_observations, load_grasp_model

    if png is not None:
        check_output_file(Path(png), "--png")  # before any work; checked again as it is written
    dev = pick_device(device)
    model, manifest = load_grasp_model(Path(model_run), dev)
    if not model.has_theta:
        raise UsageError(
            f"{model_run} is a Transporter pick model: heatmap draws Θ of a NeRF grasp model",
            hint="pass a `graspnerf transfer` run",
        )
    with open_dataset(data, verify_bytes=True) as ds:
        if len(ds) == 0:
            raise UsageError(f"dataset {ds.ref} is empty", hint="generate scenes with `graspnerf gen-scenes`")
        if not 0 <= scene_index < len(ds):
            raise UsageError(f"--scene {scene_index} is out of range: {ds.ref} has {len(ds)} scenes")
        sc = ds[scene_index]
        low, high = (np.asarray(a, dtype=np.float64) for a in ds.workspace)
        ref = ds.ref
    if section_at is not None and not (low[0] <= section_at[0] <= high[0] and low[1] <= section_at[1] <= high[1]):
        raise UsageError(  # before any work: nothing is written
            f"--section-at {section_at[0]:g},{section_at[1]:g} is outside the workspace's x-y range "
            f"[{low[0]:g}, {high[0]:g}] x [{low[1]:g}, {high[1]:g}]"
        )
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
        f"model {_run_label(Path(model_run))} (backbone: {backbone})"
    )
    draw_figure(out, result, sc.rgb[0], sc.intrinsics[0], sc.extrinsics[0], faces, grasp, title)
    summary = {"png": str(out), "scene": scene_index, "data": ref, **heatmap_summary(result, faces)}
    if section or section_at is not None:
        if section_at is None:
            x, y = (float(v) for v in result.top_cells(1)[0, :2])
            where = f"the objective on the vertical plane y = {y:.3f} m through the maximum seen from above"
        else:
            x, y = section_at
            where = f"the objective on the vertical plane y = {y:.3f} m, centred on x = {x:.3f} m"
        sec = evaluate_section(model, feats, K, E, low, high, y, section_xs(low, high, x))
        cut = face_intervals(faces, y)
        sec_png = out.with_name(f"{out.stem}-section{out.suffix or '.png'}")
        draw_section(sec_png, sec, cut, title, result.objective, where)
        summary["section"] = {"png": str(sec_png), **section_summary(sec, cut)}
    return summary
