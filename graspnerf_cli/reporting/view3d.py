"""`graspnerf view`: one scene, its cameras and (for an eval run) the optimisation, as a rerun recording.

rerun-sdk is an optional extra (``pip install -e ".[viz]"``, about 700 MB with pyarrow); nothing else
in the package imports it. The recording is built from plain arrays (`SceneContent`, `EvalContent`),
so the same content can be drawn without rerun (`draw_matplotlib`, used for the README picture).

Entity paths (all in the world frame: metres, z up, table top at z = 0):

- ``world/workspace``: the workspace box;
- ``world/cameras/<name>``: each camera's pose (camera to world) and pinhole (OpenCV axes: x right,
  y down, z forward), with ``.../image`` its RGB image and ``.../depth`` its depth map;
- ``world/points``: the coloured point cloud fused from the three depth maps;
- ``world/top_faces``: the top faces (valid suction sites) as closed line strips and a filled mesh;
- ``world/grasp/demonstrated``: the demonstrated grasp point and its approach direction d;
- eval runs only, on the timeline ``step``: ``world/candidates/initial`` (the uniform initial
  candidates, coloured by Θ when the model is loaded), ``world/candidates/top5`` and
  ``world/trajectories/top<k>`` (the final top five, followed from step 0), ``theta/top<k>`` (their Θ).

rerun's viewer asks to collect anonymous usage data; this module never changes that setting.
``rerun analytics disable`` turns it off for good.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..common.errors import UsageError
from .view_content import (
    CAMERA_NAMES,
    DeclutterContent,
    EvalContent,
    SceneContent,
    camera_to_world,
    declutter_content,
    eval_content,
    fuse_point_cloud,
    scene_content,
    viridis,
)

__all__ = [
    "DeclutterContent", "EvalContent", "SceneContent", "declutter_content", "draw_matplotlib", "eval_content",
    "fuse_point_cloud", "log_recording", "scene_content", "top_labels", "write_recording",
]  # fmt: skip

INSTALL_HINT = "pip install -e '.[viz]'"
FACE_RGB = (0, 220, 255)  # cyan, as in `datasets show`
GRASP_RGB = (255, 0, 255)  # magenta, as in `datasets show`
TOP5_RGB = ((228, 26, 28), (55, 126, 184), (77, 175, 74), (152, 78, 163), (255, 127, 0))
APPROACH_M = 0.05  # length of the drawn approach arrow


def import_rerun():
    """rerun, or a one-line usage error (exit 2) that says how to install it."""
    try:
        import rerun as rr
    except ImportError as exc:
        raise UsageError("rerun-sdk is not installed", hint=f"{INSTALL_HINT} (an optional extra, ~700 MB)") from exc
    return rr


def check_display() -> None:
    """A usage error (exit 2) when rerun's viewer has no display to open on (Linux without $DISPLAY or
    $WAYLAND_DISPLAY): a spawned viewer would then drop every message while the command exits 0."""
    import os
    import sys

    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise UsageError(
            "--spawn needs a display to open rerun's viewer on, and this machine has none ($DISPLAY and "
            "$WAYLAND_DISPLAY are unset)",
            hint="use --save FILE.rrd and open it with `rerun FILE.rrd` where there is a display",
        )


class _Logger:
    """``rec.log`` that remembers the entity paths it wrote, in order."""

    def __init__(self, rec: Any):
        self.rec = rec
        self.paths: list[str] = []

    def __call__(self, path: str, *args: Any, **kw: Any) -> None:
        self.rec.log(path, *args, **kw)
        if path not in self.paths:
            self.paths.append(path)

    def frame(self, legend: list[str], workspace: tuple[np.ndarray, np.ndarray]) -> None:
        """The legend page, the world's axes (z up) and the workspace box: what every recording opens with."""
        import rerun as rr

        self("description", rr.TextDocument("\n".join(legend), media_type=rr.MediaType.MARKDOWN), static=True)
        self("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        low, high = workspace
        self(
            "world/workspace",
            rr.LineStrips3D(_box_strips(low, high), colors=[(160, 160, 160)], radii=0.001),
            static=True,
        )


def log_declutter(rec: Any, dc: DeclutterContent) -> list[str]:
    """The episode on an ``attempt`` timeline: before each attempt, the three camera images and the top
    faces still on the table (a lifted or lost object is gone from the next attempt on); the executed
    grasp (green: lifted, red: failed, with its reason) and the attempts so far. One step past the last
    attempt shows the table as the episode left it."""
    import rerun as rr

    log = _Logger(rec)
    legend = [
        f"# {dc.title}",
        "",
        "- **world/spawned** (grey): the objects' top faces at the start of the episode;",
        "- **world/top_faces** (cyan): the top faces on the table at the `attempt` timeline's position: a lifted",
        "  or fallen object leaves at the next attempt (the episode replayed in pybullet from the run's seeds);",
        "- **world/cameras/...**: the three cameras, each with its image before that attempt;",
        "- **world/attempts/current**: the attempt at that position, green if the object was lifted and held,",
        "  red otherwise (label: the outcome and the error in mm), arrow = approach d;",
        "- **world/attempts/history**: every attempt up to that one.",
    ]
    if dc.differences:
        legend += ["", "**The replay differs from attempts.jsonl** (the record is what is drawn):"]
        legend += [f"- {d}" for d in dc.differences]
    log.frame(legend, dc.workspace)
    if dc.faces:
        loops = [np.vstack([f, f[:1]]) for f in dc.faces]
        log("world/spawned", rr.LineStrips3D(loops, colors=[(150, 150, 150)], radii=0.0006), static=True)
    if dc.intrinsics is not None and dc.extrinsics is not None and dc.images_before:
        h, w = dc.images_before[0].shape[1:3]
        for cam in range(len(dc.intrinsics)):
            _log_camera(log, _camera_name(cam), dc.intrinsics[cam], dc.extrinsics[cam], (h, w))
    xs, colors, labels = [], [], []
    for i, a in enumerate(dc.attempts):
        rec.set_time("attempt", sequence=a.attempt)
        if i < len(dc.faces_before) and dc.faces_before[i] is not None:
            _log_faces(log, dc.faces_before[i])
        if i < len(dc.images_before) and dc.images_before[i] is not None:
            for cam, img in enumerate(dc.images_before[i]):
                log(f"world/cameras/{_camera_name(cam)}/image", rr.Image(img))
        x, d = np.asarray(a.x), np.asarray(a.d) / (np.linalg.norm(a.d) or 1.0)
        color = (40, 200, 60) if a.outcome.success else (230, 40, 40)
        what = "lifted" if a.outcome.success else a.outcome.reason or "failed"
        label = f"attempt {a.attempt}: {what}, {a.translation_error_mm:.1f} mm"
        xs.append(x), colors.append(color), labels.append(label)
        log("world/attempts/current", rr.Points3D([x], colors=[color], radii=0.005, labels=[label]))
        log(
            "world/attempts/current/approach",
            rr.Arrows3D(origins=[x - APPROACH_M * d], vectors=[APPROACH_M * d], colors=[color], radii=0.0015),
        )
        log("world/attempts/history", rr.Points3D(np.array(xs), colors=colors, radii=0.003, labels=labels))
    if dc.final_faces is not None and dc.attempts:
        rec.set_time("attempt", sequence=dc.attempts[-1].attempt + 1)
        _log_faces(log, dc.final_faces)
        for path in ("world/attempts/current", "world/attempts/current/approach"):
            log(path, rr.Clear(recursive=False))
    return log.paths


def _camera_name(cam: int) -> str:
    return CAMERA_NAMES[cam] if cam < len(CAMERA_NAMES) else f"cam{cam}"


def _log_camera(log: _Logger, name: str, K: np.ndarray, E: np.ndarray, hw: tuple[int, int]) -> str:
    """A camera's pose and pinhole (static) at world/cameras/<name>; returns the entity path."""
    import rerun as rr

    base = f"world/cameras/{name}"
    R_cw, centre = camera_to_world(E)
    log(base, rr.Transform3D(translation=centre, mat3x3=R_cw), static=True)
    K = np.array(K, dtype=np.float64)
    K[0, 2] += 0.5  # OpenCV: integer pixel coordinates are pixel centres; rerun: pixel corners
    K[1, 2] += 0.5
    h, w = hw
    log(
        base,
        rr.Pinhole(image_from_camera=K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1),
        static=True,
    )
    return base


def _log_faces(log: _Logger, quads: np.ndarray) -> None:
    import rerun as rr

    loops = [np.vstack([q, q[:1]]) for q in np.asarray(quads)]
    log("world/top_faces", rr.LineStrips3D(loops, colors=[FACE_RGB], radii=0.0012))


def _box_strips(low: np.ndarray, high: np.ndarray) -> list[np.ndarray]:
    c = np.array([[x, y, z] for z in (low[2], high[2]) for y in (low[1], high[1]) for x in (low[0], high[0])])
    edges = [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    return [c[[a, b]] for a, b in edges]


def log_recording(rec: Any, sc: SceneContent, ev: EvalContent | None = None) -> list[str]:
    """Log the content into a rerun RecordingStream; returns the entity paths written."""
    log = _Logger(rec)
    log.frame(_legend(sc, ev), sc.workspace)
    _log_scene(log, sc)
    if ev is not None:
        _log_eval(rec, log, ev)
    return log.paths


def _legend(sc: SceneContent, ev: EvalContent | None) -> list[str]:
    """The recording's description page: what each entity path shows."""
    legend = [
        f"# {sc.title}",
        "",
        "World frame: metres, z up, table top at z = 0, robot base at the origin.",
        "",
        "- **world/points**: coloured point cloud fused from the three depth maps;",
        "- **world/top_faces** (cyan): the objects' top faces, the valid suction sites;",
        "- **world/grasp/demonstrated** (magenta): the demonstrated grasp point, arrow = approach d;",
        "- **world/cameras/...**: the three pinhole cameras with their images (OpenCV axes);",
        "- **world/workspace** (grey): the box candidates are sampled and clamped in.",
    ]
    if ev is not None:
        legend += [
            "- **world/candidates/initial**: the uniform initial candidates"
            + (", coloured by Θ (viridis: yellow = high)" if ev.initial_theta is not None else "")
            + ";",
            "- **world/trajectories/top1..5**, **world/candidates/top5**: the final top five, followed from step 0 "
            "(scrub the `step` timeline), labelled with their Θ and error (mm to the nearest top face); "
            "**theta/top1..5**: their Θ.",
        ]
        if ev.theta_slice is not None:
            legend.append(
                f"- **world/theta_slice**, **theta_slice/image**: the heatmap's plane, {ev.theta_slice.objective} "
                "with d = (0, 0, -1) on an x-y grid, the maximum over heights (the point sits at that height; "
                "viridis: yellow = high; the image as `graspnerf heatmap` draws it, y right, x down)."
            )
    return legend


def _log_scene(log: _Logger, sc: SceneContent) -> None:
    """The static scene: cameras with their images and depth, the point cloud, top faces, demonstrated grasp."""
    import rerun as rr

    for cam in range(sc.rgb.shape[0]):
        base = _log_camera(log, _camera_name(cam), sc.intrinsics[cam], sc.extrinsics[cam], sc.rgb.shape[1:3])
        log(f"{base}/image", rr.Image(sc.rgb[cam]), static=True)
        log(f"{base}/depth", rr.DepthImage(sc.depth[cam], meter=1.0), static=True)
    if len(sc.points):
        log("world/points", rr.Points3D(sc.points, colors=sc.point_colors, radii=0.0015), static=True)
    if sc.faces:
        loops = [np.vstack([f, f[:1]]) for f in sc.faces]
        log(
            "world/top_faces",
            rr.LineStrips3D(loops, colors=[FACE_RGB], radii=0.0012, labels=sc.face_labels),
            static=True,
        )
        verts = np.concatenate(sc.faces) + np.array([0.0, 0.0, 0.0005])
        tris = np.array(
            [[4 * i, 4 * i + 1, 4 * i + 2] for i in range(len(sc.faces))]
            + [[4 * i, 4 * i + 2, 4 * i + 3] for i in range(len(sc.faces))]
        )
        log(
            "world/top_faces/mesh",
            rr.Mesh3D(vertex_positions=verts, triangle_indices=tris, albedo_factor=[0, 220, 255, 90]),
            static=True,
        )
    if sc.grasp_x is not None:
        log(
            "world/grasp/demonstrated",
            rr.Points3D([sc.grasp_x], colors=[GRASP_RGB], radii=0.004, labels=["demonstrated grasp"]),
            static=True,
        )
        d = sc.grasp_d / (np.linalg.norm(sc.grasp_d) or 1.0)
        log(
            "world/grasp/demonstrated/approach",
            rr.Arrows3D(
                origins=[sc.grasp_x - APPROACH_M * d], vectors=[APPROACH_M * d], colors=[GRASP_RGB], radii=0.0015
            ),
            static=True,
        )


def _log_eval(rec: Any, log: _Logger, ev: EvalContent) -> None:
    """An eval run on the ``step`` timeline: initial candidates, the heatmap's plane, the top five's paths."""
    import rerun as rr

    rec.set_time("step", sequence=0)
    colors = viridis(ev.initial_theta) if ev.initial_theta is not None else np.full((len(ev.initial), 3), 150, np.uint8)
    log("world/candidates/initial", rr.Points3D(ev.initial, colors=colors, radii=0.0012))
    if ev.theta_slice is not None:
        ts = ev.theta_slice
        log(
            "world/theta_slice",
            rr.Points3D(ts.points(), colors=viridis(ts.best.ravel()), radii=0.002),
            static=True,
        )
        log("theta_slice/image", rr.Image(ts.image()), static=True)
    if ev.trajectory is not None:
        steps, k = ev.trajectory.shape[:2]
        for s in range(steps):
            rec.set_time("step", sequence=s)
            scores = None if ev.trajectory_scores is None else ev.trajectory_scores[s]
            errors = None if ev.trajectory_errors is None else ev.trajectory_errors[s]
            log(
                "world/candidates/top5",
                rr.Points3D(ev.trajectory[s], colors=[TOP5_RGB[j % 5] for j in range(k)], radii=0.003,
                            labels=top_labels(k, scores, errors), show_labels=True),
            )  # fmt: skip
            for j in range(k):
                log(
                    f"world/trajectories/top{j + 1}",
                    rr.LineStrips3D([ev.trajectory[: s + 1, j]], colors=[TOP5_RGB[j % 5]], radii=0.001),
                )
                if ev.trajectory_scores is not None:
                    log(f"theta/top{j + 1}", rr.Scalars(float(ev.trajectory_scores[s, j])))
    else:  # random / CEM: only the recorded top-k
        for step, pos in sorted(ev.records.items()):
            rec.set_time("step", sequence=step)
            log(
                "world/candidates/top5",
                rr.Points3D(pos, colors=[TOP5_RGB[j % 5] for j in range(len(pos))], radii=0.003,
                            labels=top_labels(len(pos), ev.record_scores.get(step), ev.record_errors.get(step)),
                            show_labels=True),
            )  # fmt: skip


def top_labels(k: int, scores: np.ndarray | None, errors_mm: np.ndarray | None) -> list[str]:
    """'top1: Θ 4.21, 3.2 mm' for each of the top k (Θ: the objective's sum; mm: to the nearest top face)."""
    out = []
    for j in range(k):
        parts = [f"top{j + 1}"]
        if scores is not None:
            parts.append(f"Θ {float(scores[j]):.2f}")
        if errors_mm is not None:
            parts.append(f"{float(errors_mm[j]):.1f} mm")
        out.append(parts[0] + (": " + ", ".join(parts[1:]) if len(parts) > 1 else ""))
    return out


def write_recording(
    sc: SceneContent | DeclutterContent, ev: EvalContent | None, *, save: Path | None, spawn: bool
) -> list[str]:
    """Log to a .rrd file (``save``) and/or a spawned viewer; returns the entity paths."""
    rr = import_rerun()
    rec = rr.RecordingStream("graspnerf")
    if save is not None:
        if save.suffix != ".rrd":
            raise UsageError(f"--save {save} must end in .rrd")
        from ..common.outputs import check_output_file

        check_output_file(save, "--save")
        save.parent.mkdir(parents=True, exist_ok=True)
        tmp = save.with_name(save.name + ".tmp")
        rec.save(str(tmp))
    if spawn and save is None:
        rec.spawn()  # a viewer process, streaming as we log
    paths = log_declutter(rec, sc) if isinstance(sc, DeclutterContent) else log_recording(rec, sc, ev)
    rec.disconnect()  # flushes every chunk to the file
    if save is not None:
        tmp.replace(save)
        if spawn:  # a viewer process opens the finished file
            import subprocess
            import sys

            subprocess.Popen([sys.executable, "-m", "rerun", str(save)], stdin=subprocess.DEVNULL)
    return paths


def draw_matplotlib(sc: SceneContent, ev: EvalContent | None, out: Path) -> Path:
    """The same 3-D content drawn with matplotlib (NOT a rerun screenshot), in two panels: the whole
    setup with the three cameras, and a close-up of the workspace."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..common.outputs import output_path

    fig = plt.figure(figsize=(16, 7.5))
    for i, zoom in enumerate((False, True)):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d", computed_zorder=False)  # draw order = call order
        _draw_3d(ax, sc, ev, zoom=zoom)
        ax.set_title("close-up of the workspace" if zoom else "the setup: cameras, workspace, scene", fontsize=10)
        if not zoom:  # one legend below both panels, clear of the drawing
            handles, labels = ax.get_legend_handles_labels()
            fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.06), ncol=3, fontsize=8,
                       frameon=False)  # fmt: skip
    fig.suptitle(
        sc.title + "\n(matplotlib drawing of what `graspnerf view` records; not a rerun screenshot)", fontsize=11
    )
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.1, wspace=0.05)
    with output_path(Path(out), "--png") as tmp:
        fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return Path(out)


def _draw_3d(ax: Any, sc: SceneContent, ev: EvalContent | None, *, zoom: bool) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    rng = np.random.default_rng(0)
    low, high = sc.workspace
    pts, cols = sc.points, sc.point_colors
    if zoom:  # matplotlib does not clip 3-D artists to the axes' limits
        inside = np.all((pts[:, :2] >= low[:2] - 0.02) & (pts[:, :2] <= high[:2] + 0.02), axis=1)
        pts, cols = pts[inside], cols[inside]
    if len(pts):
        sel = rng.choice(len(pts), size=min(len(pts), 15000), replace=False)
        ax.scatter(*pts[sel].T, c=cols[sel] / 255.0, s=0.8 if zoom else 0.4, depthshade=False,
                   label="point cloud fused from depth")  # fmt: skip
    for seg in _box_strips(*sc.workspace):
        ax.plot(*seg.T, color="0.55", lw=0.7)
    ax.plot([], [], color="0.55", lw=1, label="workspace box")
    if sc.faces:
        ax.add_collection3d(
            Poly3DCollection(sc.faces, facecolors=(0, 0.86, 1, 0.45), edgecolors=(0, 0.55, 0.8), linewidths=1.5)
        )
        ax.plot([], [], color=(0, 0.55, 0.8), lw=4, label="top faces (valid suction sites)")
    for cam in range(0 if zoom else sc.rgb.shape[0]):  # the close-up leaves the cameras out
        R_cw, centre = camera_to_world(sc.extrinsics[cam])
        h, w = sc.rgb.shape[1:3]
        Kinv = np.linalg.inv(sc.intrinsics[cam])
        corners = np.array([[-0.5, -0.5, 1], [w - 0.5, -0.5, 1], [w - 0.5, h - 0.5, 1], [-0.5, h - 0.5, 1]]) @ Kinv.T
        corners = (corners * 0.12) @ R_cw.T + centre
        for c in corners:
            ax.plot(*np.stack([centre, c]).T, color="k", lw=0.7)
        ax.plot(*np.vstack([corners, corners[:1]]).T, color="k", lw=0.7)
        ax.text(*centre, f" {CAMERA_NAMES[cam]}", fontsize=9)
    ax.plot([], [], color="k", lw=1, label="cameras (pinhole frusta)")
    if ev is not None:
        sel = rng.choice(len(ev.initial), size=min(len(ev.initial), 2000), replace=False)
        label = "initial candidates" + (" (colour: Σ Θ, yellow = high)" if ev.initial_theta is not None else "")
        color = ev.initial_theta[sel] if ev.initial_theta is not None else "0.4"
        ax.scatter(*ev.initial[sel].T, c=color, cmap="viridis", s=4, alpha=0.6, depthshade=False, label=label)
        if ev.trajectory is not None:
            for j in range(ev.trajectory.shape[1]):
                col = np.array(TOP5_RGB[j % 5]) / 255.0
                ax.plot(*ev.trajectory[:, j].T, "-", color=col, lw=2, label=f"top {j + 1}: path from step 0 (dot: end)")
                ax.scatter(*ev.trajectory[-1, j], marker="o", s=30, color=col, edgecolors="k", depthshade=False)
    if sc.grasp_x is not None:
        d = sc.grasp_d / (np.linalg.norm(sc.grasp_d) or 1.0)
        ax.quiver(*(sc.grasp_x - APPROACH_M * d), *(APPROACH_M * d), color=np.array(GRASP_RGB) / 255.0, lw=2.5)
        ax.scatter(*sc.grasp_x, marker="*", s=280, c=[np.array(GRASP_RGB) / 255.0], edgecolors="k", depthshade=False,
                   label="demonstrated grasp (arrow: approach d)")  # fmt: skip
    if zoom:
        lo, hi = low - np.array([0.02, 0.02, 0.0]), high + np.array([0.02, 0.02, 0.0])
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(0, hi[2] + 0.02))
        ax.set_box_aspect((hi[0] - lo[0], hi[1] - lo[1], hi[2] + 0.02))
    else:
        centres = np.array([camera_to_world(E)[1] for E in sc.extrinsics])
        lo = np.minimum(low, centres.min(0)) - 0.03
        hi = np.maximum(high, centres.max(0)) + 0.03
        ctr, r = (lo + hi) / 2, float((hi - lo).max()) / 2
        ax.set(xlim=(ctr[0] - r, ctr[0] + r), ylim=(ctr[1] - r, ctr[1] + r), zlim=(0, 2 * r))
        ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=30 if zoom else 25, azim=-160)
