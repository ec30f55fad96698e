"""What `graspnerf view` shows, as plain arrays: a dataset scene (`SceneContent`: cameras, images,
depth, the fused point cloud, top faces, the demonstrated grasp), what an eval run adds
(`EvalContent`: the initial candidates, their Θ, the top five's paths, the heatmap's plane) and a
declutter episode replayed (`DeclutterContent`). reporting/view3d.py records them with rerun or
draws them with matplotlib; nothing here imports rerun."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..common.errors import UsageError, ValidationError

CAMERA_NAMES = ("front", "left", "right")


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
        return viridis(self.best.T.ravel()).reshape(len(self.xs), len(self.ys), 3)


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
    from ..grasping.evaluation.declutter_manifest import DeclutterManifest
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
        f"declutter {run.path.name}: episode {episode}, set {m.object_set}, {m.method_label}, "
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
    from ..grasping.evaluation.eval_manifest import EvalManifest
    from ..grasping.search.search_space import Box, initial_candidates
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
        from ..grasping.evaluation.metrics import MM, translation_error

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


def _theta_on(model_dir: Path, sc: SceneContent, x: np.ndarray, cfg: Any, device: str) -> tuple[np.ndarray, ThetaSlice]:
    """Θ (the objective's views summed) at the candidates x, and the heatmap's plane on the same views."""
    import torch

    from ..common.torch_utils import pick_device
    from ..grasping.search.objective import ThetaObjective
    from ..grasping.search.optimize import scores_only
    from ..inference.heatmap import evaluate_grid
    from ..inference.load import encode_observations, load_grasp_model

    if not (model_dir / "manifest.json").is_file():
        raise UsageError(f"the eval run's model {model_dir} is not there", hint="pass --no-theta to skip Θ")
    model, _ = load_grasp_model(model_dir, pick_device(device))
    if not model.has_theta:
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


def viridis(values: np.ndarray) -> np.ndarray:
    import matplotlib

    v = np.asarray(values, dtype=np.float64)
    lo, hi = np.nanmin(v), np.nanmax(v)
    t = (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)
    return (matplotlib.colormaps["viridis"](t)[:, :3] * 255).astype(np.uint8)
