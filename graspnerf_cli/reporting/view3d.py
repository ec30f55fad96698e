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

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..common.errors import UsageError, ValidationError

CAMERA_NAMES = ("front", "left", "right")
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


@dataclass
class SceneContent:
    """What `view --data` shows, as arrays (world frame, metres)."""

    title: str
    rgb: np.ndarray  # (V, H, W, 3) uint8
    depth: np.ndarray  # (V, H, W) float32, camera-frame z
    intrinsics: np.ndarray  # (V, 3, 3)
    extrinsics: np.ndarray  # (V, 4, 4) world-to-camera
    workspace: tuple[np.ndarray, np.ndarray]
    faces: list[np.ndarray]  # (4, 3) quads
    face_labels: list[str]
    grasp_x: np.ndarray | None  # (3,)
    grasp_d: np.ndarray  # (3,)
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (P, 3) fused cloud
    point_colors: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.uint8))


@dataclass
class EvalContent:
    """What `view --eval` adds: the initial candidates (and their Θ) and the final top five's paths."""

    initial: np.ndarray  # (N, 3)
    initial_theta: np.ndarray | None  # (N,) Σ over the objective's views, or None
    trajectory: np.ndarray | None  # (S+1, k, 3)
    trajectory_scores: np.ndarray | None  # (S+1, k)
    records: dict[int, np.ndarray]  # recorded step -> (k, 3) top-k positions
    label: str


@dataclass
class DeclutterContent:
    """What `view --declutter` shows: one episode's spawned top faces and its executed attempts."""

    title: str
    workspace: tuple[np.ndarray, np.ndarray]
    faces: list[np.ndarray]  # (4, 3) quads of the objects spawned at the episode's start
    attempts: list[Any]  # AttemptRecord, in order


def declutter_content(run_dir: Path, episode: int) -> DeclutterContent:
    """Episode ``episode`` of a declutter run: its objects rebuilt from the run's seeds (the same
    generator as the run) and its attempts from attempts.jsonl."""
    from ..common.runs import RunDir
    from ..grasping.declutter_manifest import DeclutterManifest
    from ..sim.tasks import sample_episode
    from .declutter import load_attempts

    run = RunDir(Path(run_dir))
    m: DeclutterManifest = run.load_manifest(DeclutterManifest)  # type: ignore[assignment]
    if not 0 <= episode < len(m.episode_seeds):
        raise UsageError(f"--episode {episode} is outside the run's 0..{len(m.episode_seeds) - 1}")
    attempts = [a for a in load_attempts(run.path, m) if a.episode == episode]
    placements = sample_episode(m.sim, m.episode_seeds[episode], episode)[0].placements
    faces = [q for pl in placements for q in pl.face_corners()]
    ws = m.sim.workspace
    ok = sum(a.outcome.success for a in attempts)
    title = (
        f"declutter {run.path.name}: episode {episode}, set {m.object_set}, {m.method}, "
        f"{ok}/{len(attempts)} grasps succeeded"
    )
    return DeclutterContent(title, (np.asarray(ws.low), np.asarray(ws.high)), faces, attempts)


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
    """The episode on an ``attempt`` timeline: each executed grasp (green: lifted, red: failed, with its
    reason), the attempts so far, and the objects spawned at the start."""
    import rerun as rr

    log = _Logger(rec)
    legend = [
        f"# {dc.title}",
        "",
        "- **world/top_faces** (cyan): the objects spawned at the start of the episode;",
        "- **world/attempts/current**: the attempt at the `attempt` timeline's position, green if the object",
        "  was lifted and held, red otherwise (label: the outcome), arrow = approach d;",
        "- **world/attempts/history**: every attempt up to that one.",
    ]
    log.frame(legend, dc.workspace)
    if dc.faces:
        loops = [np.vstack([f, f[:1]]) for f in dc.faces]
        log("world/top_faces", rr.LineStrips3D(loops, colors=[FACE_RGB], radii=0.0012), static=True)
    xs, colors, labels = [], [], []
    for a in dc.attempts:
        rec.set_time("attempt", sequence=a.attempt)
        x, d = np.asarray(a.x), np.asarray(a.d) / (np.linalg.norm(a.d) or 1.0)
        color = (40, 200, 60) if a.outcome.success else (230, 40, 40)
        label = f"attempt {a.attempt}: " + ("lifted" if a.outcome.success else a.outcome.reason or "failed")
        xs.append(x), colors.append(color), labels.append(label)
        log("world/attempts/current", rr.Points3D([x], colors=[color], radii=0.005, labels=[label]))
        log(
            "world/attempts/current/approach",
            rr.Arrows3D(origins=[x - APPROACH_M * d], vectors=[APPROACH_M * d], colors=[color], radii=0.0015),
        )
        log("world/attempts/history", rr.Points3D(np.array(xs), colors=colors, radii=0.003, labels=labels))
    return log.paths


def camera_to_world(E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_cw (3, 3), centre (3,)) of a world-to-camera matrix: x_world = R_cw x_cam + centre."""
    R, t = E[:3, :3], E[:3, 3]
    return R.T, -R.T @ t


def fuse_point_cloud(
    rgb: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    workspace: tuple[np.ndarray, np.ndarray],
    *,
    margin: float = 0.05,
    stride: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project every camera's depth (camera-frame z) to world points; keep those inside the
    workspace box grown by ``margin`` in x and y (from the table top up). Returns (P, 3), (P, 3) uint8."""
    low, high = (np.asarray(a, dtype=np.float64) for a in workspace)
    pts, cols = [], []
    for cam in range(rgb.shape[0]):
        h, w = depth[cam].shape
        v, u = np.mgrid[0:h:stride, 0:w:stride]
        z = depth[cam][v, u].astype(np.float64)
        ok = np.isfinite(z) & (z > 0)
        # OpenCV pixel centres: pixel (u, v) is the ray through K^-1 (u, v, 1)
        uv1 = np.stack([u[ok], v[ok], np.ones(ok.sum())], axis=1)
        cam_pts = (uv1 @ np.linalg.inv(intrinsics[cam]).T) * z[ok][:, None]
        R_cw, centre = camera_to_world(extrinsics[cam])
        world = cam_pts @ R_cw.T + centre
        keep = (
            (world[:, 0] >= low[0] - margin)
            & (world[:, 0] <= high[0] + margin)
            & (world[:, 1] >= low[1] - margin)
            & (world[:, 1] <= high[1] + margin)
            & (world[:, 2] >= -0.005)
            & (world[:, 2] <= high[2] + margin)
        )
        pts.append(world[keep])
        cols.append(rgb[cam][v[ok], u[ok]][keep])
    return np.concatenate(pts), np.concatenate(cols).astype(np.uint8)


def scene_content(ds: Any, index: int, *, title: str | None = None) -> SceneContent:
    """The arrays of scene ``index`` of an open dataset."""
    if not 0 <= index < len(ds):
        raise UsageError(f"--scene {index} is out of range", hint=f"{ds.ref} has scenes 0..{len(ds) - 1}")
    s = ds[index]
    names = {c.index: c.name for c in ds.manifest.catalog}
    faces, labels = [], []
    for j in range(len(s.obj_shape)):
        if s.obj_shape[j] < 0:
            continue
        for k in range(int(s.top_face_count[j])):
            faces.append(np.asarray(s.top_faces[j, k], dtype=np.float64))
            labels.append(f"slot {j}: {names.get(int(s.obj_shape[j]), str(int(s.obj_shape[j])))}")
    ws = (np.asarray(ds.workspace.low), np.asarray(ds.workspace.high))
    pts, cols = fuse_point_cloud(s.rgb, s.depth, s.intrinsics, s.extrinsics, ws)
    return SceneContent(
        title=title or f"{ds.ref} scene {index} (episode {s.episode}, step {s.step}, {s.obj_count} object(s))",
        rgb=s.rgb,
        depth=s.depth,
        intrinsics=np.asarray(s.intrinsics, dtype=np.float64),
        extrinsics=np.asarray(s.extrinsics, dtype=np.float64),
        workspace=ws,
        faces=faces,
        face_labels=labels,
        grasp_x=np.asarray(s.grasp_x, dtype=np.float64) if int(s.grasp_object) >= 0 else None,
        grasp_d=np.asarray(s.grasp_d, dtype=np.float64),
        points=pts,
        point_colors=cols,
    )


def eval_content(run_dir: Path, scene: int, *, theta: bool, device: str = "cpu") -> tuple[SceneContent, EvalContent]:
    """An eval run's scene: the dataset scene it names, plus its candidates and trajectories.

    results.jsonl keeps the top-k at every recorded step and (gradient runs) the final top five's
    trajectories, not the initial candidates: those are regenerated exactly from the run's seed
    (``config.seed + scene``), as `evaluate` drew them. With ``theta``, the grasp model the manifest
    names is loaded and Θ evaluated on them (the objective's views summed)."""
    from ..common.runs import RunDir
    from ..data import open_dataset
    from ..grasping.eval_manifest import EvalManifest
    from ..grasping.search_space import Box, initial_candidates
    from .runs import read_eval_results

    run = RunDir(Path(run_dir))
    manifest: EvalManifest = run.load_manifest(EvalManifest)  # type: ignore[assignment]
    results = {r.scene: r for r in read_eval_results(run.path)}
    if scene not in results:
        shown = ", ".join(str(s) for s in sorted(results)[:10])
        raise UsageError(f"--scene {scene} was not evaluated in {run.path}", hint=f"it holds scenes {shown}")
    res = results[scene]
    try:
        ds = open_dataset(manifest.dataset.path)
    except (UsageError, ValidationError):
        ds = open_dataset(manifest.dataset.ref)
    with ds:
        if ds.fingerprint != manifest.dataset.fingerprint:
            raise ValidationError(f"dataset {ds.ref} changed since {run.path} was evaluated (fingerprint differs)")
        title = (
            f"{ds.ref} scene {scene}: {manifest.method}, {manifest.views}-view(s), "
            f"{manifest.model.head} / {manifest.model.backbone} ({Path(manifest.model.path).name})"
        )
        sc = scene_content(ds, scene, title=title)
        cfg = manifest.config
        init = initial_candidates(Box.of(ds.workspace), cfg, cfg.seed + scene).double().numpy()
        scores = None
        if theta:
            scores = _theta_on(Path(manifest.model.path), sc, init, cfg, device)
    records = {int(k): np.asarray(r.positions, dtype=np.float64) for k, r in res.records.items()}
    ev = EvalContent(
        initial=init,
        initial_theta=scores,
        trajectory=None if res.trajectory is None else np.asarray(res.trajectory, dtype=np.float64),
        trajectory_scores=None if res.trajectory_scores is None else np.asarray(res.trajectory_scores),
        records=records,
        label=f"{manifest.method} {manifest.views}v",
    )
    return sc, ev


def _theta_on(model_dir: Path, sc: SceneContent, x: np.ndarray, cfg: Any, device: str) -> np.ndarray:
    import torch

    from ..common.torch_utils import pick_device
    from ..grasping.objective import ThetaObjective
    from ..grasping.optimize import scores_only
    from ..inference.load import encode_observations, load_grasp_model

    if not (model_dir / "manifest.json").is_file():
        raise UsageError(f"the eval run's model {model_dir} is not there", hint="pass --no-theta to skip Θ")
    model, _ = load_grasp_model(model_dir, pick_device(device))
    if not hasattr(model, "nerf"):
        raise UsageError(f"{model_dir} is a Transporter pick model: it has no Θ to draw", hint="pass --no-theta")
    feats = encode_observations(model, sc.rgb, sc.intrinsics, sc.extrinsics)
    obj = ThetaObjective(model, feats, sc.intrinsics, sc.extrinsics, views=range(cfg.views), direction=cfg.direction)
    return scores_only(obj, torch.as_tensor(x, dtype=torch.float32), cfg.chunk).double().cpu().numpy()


def _viridis(values: np.ndarray) -> np.ndarray:
    import matplotlib

    v = np.asarray(values, dtype=np.float64)
    lo, hi = np.nanmin(v), np.nanmax(v)
    t = (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)
    return (matplotlib.colormaps["viridis"](t)[:, :3] * 255).astype(np.uint8)


def _box_strips(low: np.ndarray, high: np.ndarray) -> list[np.ndarray]:
    c = np.array([[x, y, z] for z in (low[2], high[2]) for y in (low[1], high[1]) for x in (low[0], high[0])])
    edges = [(0, 1), (1, 3), (3, 2), (2, 0), (4, 5), (5, 7), (7, 6), (6, 4), (0, 4), (1, 5), (2, 6), (3, 7)]
    return [c[[a, b]] for a, b in edges]


def log_recording(rec: Any, sc: SceneContent, ev: EvalContent | None = None) -> list[str]:
    """Log the content into a rerun RecordingStream; returns the entity paths written."""
    import rerun as rr

    log = _Logger(rec)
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
            "(scrub the `step` timeline); **theta/top1..5**: their Θ.",
        ]
    log.frame(legend, sc.workspace)
    for cam in range(sc.rgb.shape[0]):
        name = CAMERA_NAMES[cam] if cam < len(CAMERA_NAMES) else f"cam{cam}"
        base = f"world/cameras/{name}"
        R_cw, centre = camera_to_world(sc.extrinsics[cam])
        log(base, rr.Transform3D(translation=centre, mat3x3=R_cw), static=True)
        h, w = sc.rgb.shape[1:3]
        K = sc.intrinsics[cam].copy()
        K[0, 2] += 0.5  # OpenCV: integer pixel coordinates are pixel centres; rerun: pixel corners
        K[1, 2] += 0.5
        log(
            base,
            rr.Pinhole(
                image_from_camera=K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF, image_plane_distance=0.1
            ),
            static=True,
        )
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
    if ev is None:
        return log.paths
    rec.set_time("step", sequence=0)
    colors = (
        _viridis(ev.initial_theta) if ev.initial_theta is not None else np.full((len(ev.initial), 3), 150, np.uint8)
    )
    log("world/candidates/initial", rr.Points3D(ev.initial, colors=colors, radii=0.0012))
    if ev.trajectory is not None:
        steps, k = ev.trajectory.shape[:2]
        for s in range(steps):
            rec.set_time("step", sequence=s)
            log(
                "world/candidates/top5",
                rr.Points3D(ev.trajectory[s], colors=[TOP5_RGB[j % 5] for j in range(k)], radii=0.003,
                            labels=[f"top{j + 1}" for j in range(k)]),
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
                rr.Points3D(pos, colors=[TOP5_RGB[j % 5] for j in range(len(pos))], radii=0.003),
            )
    return log.paths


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
        if not zoom:
            ax.legend(loc="upper left", fontsize=8, framealpha=0.85, bbox_to_anchor=(-0.1, 1.0))
    fig.suptitle(
        sc.title + "\n(matplotlib drawing of what `graspnerf view` records; not a rerun screenshot)", fontsize=11
    )
    fig.subplots_adjust(left=0.02, right=0.98, wspace=0.05)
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
