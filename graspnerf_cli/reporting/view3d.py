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
    record_scores: dict[int, np.ndarray] = field(default_factory=dict)  # recorded step -> (k,) Θ
    record_errors: dict[int, np.ndarray] = field(default_factory=dict)  # recorded step -> (k,) mm
    trajectory_errors: np.ndarray | None = None  # (S+1, k) mm to the nearest top face
    theta_slice: ThetaSlice | None = None


@dataclass
class ThetaSlice:
    """The heatmap's plane (`graspnerf heatmap`, inference/heatmap.py): Σ Θ on an x-y grid of the
    workspace, d = (0, 0, -1), the maximum over heights per cell, and the height of that maximum."""

    xs: np.ndarray  # (nx,) cell centres, m
    ys: np.ndarray  # (ny,)
    best: np.ndarray  # (ny, nx) Σ Θ
    best_z: np.ndarray  # (ny, nx) m
    objective: str

    def points(self) -> np.ndarray:
        gy, gx = np.meshgrid(self.ys, self.xs, indexing="ij")
        return np.stack([gx.ravel(), gy.ravel(), self.best_z.ravel()], axis=1)

    def image(self) -> np.ndarray:
        """(nx, ny, 3) uint8, viridis, as `heatmap` draws the table: y to the right, x downwards."""
        return _viridis(self.best.T.ravel()).reshape(len(self.xs), len(self.ys), 3)


@dataclass
class DeclutterContent:
    """What `view --declutter` shows: one episode replayed (reporting/episode_strip.py), with the top
    faces and the three camera images before every attempt, and the attempts' records."""

    title: str
    workspace: tuple[np.ndarray, np.ndarray]
    faces: list[np.ndarray]  # (4, 3) quads of the objects spawned at the episode's start
    attempts: list[Any]  # AttemptRecord, in order
    faces_before: list[np.ndarray] = field(default_factory=list)  # per attempt (Q, 4, 3): what is on the table
    images_before: list[np.ndarray] = field(default_factory=list)  # per attempt (V, H, W, 3)
    final_faces: np.ndarray | None = None  # (Q, 4, 3) after the last attempt
    intrinsics: np.ndarray | None = None  # (V, 3, 3)
    extrinsics: np.ndarray | None = None  # (V, 4, 4)
    differences: list[str] = field(default_factory=list)  # where the replay differs from the record


def declutter_content(run_dir: Path, episode: int) -> DeclutterContent:
    """Episode ``episode`` of a declutter run, replayed in pybullet from the run's seeds and its
    recorded grasps (as the episode strip does): the objects lifted or lost leave the scene as they
    did in the run, and every camera is rendered before each attempt. Where the replay differs from
    attempts.jsonl, the recording's description says so."""
    from ..common.runs import RunDir
    from ..grasping.declutter_manifest import DeclutterManifest
    from .declutter import DeclutterRun
    from .episode_strip import replay_episode

    run = RunDir(Path(run_dir))
    m: DeclutterManifest = run.load_manifest(DeclutterManifest)  # type: ignore[assignment]
    if not 0 <= episode < len(m.episode_seeds):
        raise UsageError(f"--episode {episode} is outside the run's 0..{len(m.episode_seeds) - 1}")
    rp = replay_episode(DeclutterRun(run.path, m), episode, all_cameras=True)
    attempts = [a.record for a in rp.attempts]
    faces = [q for pl in _spawned(m, episode) for q in pl.face_corners()]
    ws = m.sim.workspace
    ok = sum(a.outcome.success for a in attempts)
    title = (
        f"declutter {run.path.name}: episode {episode}, set {m.object_set}, {m.method}, "
        f"{ok}/{len(attempts)} grasps succeeded"
    )
    diffs = [f"attempt {a.record.attempt}: {d}" for a in rp.attempts for d in a.differences]
    return DeclutterContent(
        title, (np.asarray(ws.low), np.asarray(ws.high)), faces, attempts,
        faces_before=[a.faces for a in rp.attempts], images_before=[a.images for a in rp.attempts],
        final_faces=rp.final_faces, intrinsics=rp.intrinsics, extrinsics=rp.extrinsics, differences=diffs,
    )  # fmt: skip


def _spawned(m: Any, episode: int) -> list[Any]:
    from ..sim.tasks import sample_episode

    return list(sample_episode(m.sim, m.episode_seeds[episode], episode)[0].placements)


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
        scores = theta_slice = None
        if theta:
            scores, theta_slice = _theta_on(Path(manifest.model.path), sc, init, cfg, device)
    records = {int(k): np.asarray(r.positions, dtype=np.float64) for k, r in res.records.items()}
    traj = None if res.trajectory is None else np.asarray(res.trajectory, dtype=np.float64)
    traj_err = None
    if traj is not None and len(res.quads):
        from ..grasping.metrics import MM, translation_error

        quads = np.asarray(res.quads, dtype=np.float64)
        traj_err = (translation_error(traj.reshape(-1, 3), quads) * MM).reshape(traj.shape[:2])
    ev = EvalContent(
        initial=init,
        initial_theta=scores,
        trajectory=traj,
        trajectory_scores=None if res.trajectory_scores is None else np.asarray(res.trajectory_scores),
        records=records,
        label=f"{manifest.method} {manifest.views}v",
        record_scores={int(k): np.asarray(r.scores, dtype=np.float64) for k, r in res.records.items()},
        record_errors={int(k): np.asarray(r.errors_mm, dtype=np.float64) for k, r in res.records.items()},
        trajectory_errors=traj_err,
        theta_slice=theta_slice,
    )
    return sc, ev


SLICE_RESOLUTION = 40  # cells along the workspace's longer side (heatmap's default is 64: this keeps view quick)
SLICE_Z_LEVELS = 8


def _theta_on(
    model_dir: Path, sc: SceneContent, x: np.ndarray, cfg: Any, device: str
) -> tuple[np.ndarray, ThetaSlice]:
    """Θ (the objective's views summed) at the candidates x, and the heatmap's plane on the same views."""
    import torch

    from ..common.torch_utils import pick_device
    from ..grasping.objective import ThetaObjective
    from ..grasping.optimize import scores_only
    from ..inference.heatmap import evaluate_grid
    from ..inference.load import encode_observations, load_grasp_model

    if not (model_dir / "manifest.json").is_file():
        raise UsageError(f"the eval run's model {model_dir} is not there", hint="pass --no-theta to skip Θ")
    model, _ = load_grasp_model(model_dir, pick_device(device))
    if not hasattr(model, "nerf"):
        raise UsageError(f"{model_dir} is a Transporter pick model: it has no Θ to draw", hint="pass --no-theta")
    feats = encode_observations(model, sc.rgb, sc.intrinsics, sc.extrinsics)
    obj = ThetaObjective(model, feats, sc.intrinsics, sc.extrinsics, views=range(cfg.views), direction=cfg.direction)
    scores = scores_only(obj, torch.as_tensor(x, dtype=torch.float32), cfg.chunk).double().cpu().numpy()
    v = cfg.views  # the heatmap's views: the first v cameras, encoded on their own
    if v != feats.shape[0]:
        feats = encode_observations(model, sc.rgb[:v], sc.intrinsics[:v], sc.extrinsics[:v])
    K = torch.as_tensor(sc.intrinsics[:v], dtype=feats.dtype, device=feats.device)
    E = torch.as_tensor(sc.extrinsics[:v], dtype=feats.dtype, device=feats.device)
    low, high = (np.asarray(a, dtype=np.float64) for a in sc.workspace)
    grid = evaluate_grid(model, feats, K, E, low, high, resolution=SLICE_RESOLUTION, z="auto",
                         z_levels=SLICE_Z_LEVELS)  # fmt: skip
    return scores, ThetaSlice(grid.xs, grid.ys, grid.best, grid.best_z, grid.objective)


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
            "(scrub the `step` timeline), labelled with their Θ and error (mm to the nearest top face); "
            "**theta/top1..5**: their Θ.",
        ]
        if ev.theta_slice is not None:
            legend.append(
                f"- **world/theta_slice**, **theta_slice/image**: the heatmap's plane, {ev.theta_slice.objective} "
                "with d = (0, 0, -1) on an x-y grid, the maximum over heights (the point sits at that height; "
                "viridis: yellow = high; the image as `graspnerf heatmap` draws it, y right, x down)."
            )
    log.frame(legend, sc.workspace)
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
    if ev is None:
        return log.paths
    rec.set_time("step", sequence=0)
    colors = (
        _viridis(ev.initial_theta) if ev.initial_theta is not None else np.full((len(ev.initial), 3), 150, np.uint8)
    )
    log("world/candidates/initial", rr.Points3D(ev.initial, colors=colors, radii=0.0012))
    if ev.theta_slice is not None:
        ts = ev.theta_slice
        log(
            "world/theta_slice",
            rr.Points3D(ts.points(), colors=_viridis(ts.best.ravel()), radii=0.002),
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
    return log.paths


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
