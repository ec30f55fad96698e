"""declutter-episode-<run>-episode<E>.png: one clutter-removal episode as a strip of camera images.

A declutter run keeps no images, only its seeds, its configs and one AttemptRecord per grasp. The strip
replays the episode in pybullet: it spawns the episode's objects from the run's seeds (as `declutter`
did), and before each recorded attempt renders camera 0, then re-executes the recorded grasp with the
run's gripper, removes what the record says was lifted, lets the scene settle and removes what fell off
the table, in `declutter`'s order. Physics is deterministic, so a faithful replay shows the scene each
grasp was chosen on. Every attempt is checked against its record: the number of objects on the table
and the translation error of x against the top faces before it, and the outcome (success, reason,
object) and the objects lost after it. A difference is kept on the panel and in the figure's title
(and logged by `report`), never drawn over silently.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..common.errors import UsageError, ValidationError
from ..grasping.evaluation.declutter_manifest import AttemptRecord
from ..sim.cameras import Camera
from ..sim.gripper import GraspOutcome
from .declutter import REDO_HINT, DeclutterRun, load_attempts

ERROR_TOLERANCE_MM = 0.5  # the replayed translation error must match the recorded one this closely
APPROACH_DRAWN = 0.05  # m of the approach line drawn back along -d from x


@dataclass
class ReplayedAttempt:
    record: AttemptRecord
    rgb: np.ndarray  # (H, W, 3) uint8: the camera's image of the scene before the attempt
    uv: np.ndarray  # (2,) pixel (u, v) of the recorded grasp x
    contact_uv: np.ndarray | None  # (2,) pixel of the recorded first contact (None: no contact)
    approach_uv: np.ndarray  # (2, 2) pixels of x - APPROACH_DRAWN d and of x
    replayed: GraspOutcome
    differences: list[str] = field(default_factory=list)  # the replay against the record; empty: agrees
    images: np.ndarray | None = None  # (V, H, W, 3) every camera before the attempt (``all_cameras``)
    faces: np.ndarray | None = None  # (Q, 4, 3) the top faces on the table before the attempt


@dataclass
class EpisodeReplay:
    run: DeclutterRun
    episode: int
    camera: Camera
    attempts: list[ReplayedAttempt]
    final_rgb: np.ndarray  # (H, W, 3) after the last attempt
    final_left: int  # objects on the table at the end
    view: tuple[float, float, float, float]  # (u0, u1, v0, v1) pixels drawn: the workspace's part of the image
    final_faces: np.ndarray | None = None  # (Q, 4, 3) the top faces left at the end
    intrinsics: np.ndarray | None = None  # (V, 3, 3) of the simulator's cameras
    extrinsics: np.ndarray | None = None  # (V, 4, 4) world-to-camera

    @property
    def first_difference(self) -> int | None:
        """Index of the first attempt whose replay differs from its record (None: all agree)."""
        return next((i for i, a in enumerate(self.attempts) if a.differences), None)

    @property
    def recorded_removals(self) -> list[int]:
        return [a.record.outcome.object_slot for a in self.attempts if a.record.outcome.success]

    @property
    def replayed_removals(self) -> list[int]:
        return [a.replayed.object_slot for a in self.attempts if a.replayed.success]


def _verdict(o: GraspOutcome) -> tuple:
    return o.success, o.reason, o.object_slot


def _outcome_text(o: GraspOutcome) -> str:
    if o.success:
        return f"lifted slot {o.object_slot}"
    return o.reason or "failed"


def replay_episode(run: DeclutterRun, episode: int = 0, camera: int = 0, *, all_cameras: bool = False) -> EpisodeReplay:
    """Replay episode ``episode`` of a declutter run (see the module docstring); ``all_cameras`` keeps
    every camera's image before each attempt (`view --declutter`), not only ``camera``'s."""
    from ..grasping.evaluation.declutter import LOST_BELOW, SETTLE_S
    from ..grasping.evaluation.metrics import MM, translation_error
    from ..sim import Simulator
    from ..sim.execute import execute_grasp
    from ..sim.physics import PhysicsScene
    from ..sim.tasks import sample_episode

    m = run.manifest
    if not 0 <= episode < len(m.episode_seeds):
        raise UsageError(f"--episode {episode} is outside the episodes 0..{len(m.episode_seeds) - 1} of {run.path}")
    records = sorted((a for a in load_attempts(run.path, m) if a.episode == episode), key=lambda a: a.attempt)
    counted = next((e.attempts for e in m.summary.per_episode if e.episode == episode), None)
    if (counted is not None and counted != len(records)) or [a.attempt for a in records] != list(range(len(records))):
        raise ValidationError(
            f"{run.path / m.attempts_file}: episode {episode} has attempts {[a.attempt for a in records]}, "
            f"the manifest counts {counted}",
            hint=REDO_HINT,
        )
    placements = sample_episode(m.sim, m.episode_seeds[episode], episode)[0].placements
    out: list[ReplayedAttempt] = []
    # Always the CPU renderer: it draws the same scene as EGL (K holds for both, and rendering does not
    # touch the physics), and loading Mesa's EGL into the report's process can crash a later import of
    # triton (both bring an LLVM).
    with Simulator(m.sim.model_copy(update={"renderer": "tiny"})) as sim:
        cam = sim.cameras[camera]
        scene = PhysicsScene(sim, placements)
        for rec in records:
            x, d = np.asarray(rec.x, dtype=np.float64), np.asarray(rec.d, dtype=np.float64)
            faces = scene.all_top_faces()
            images = scene.render_rgb() if all_cameras else None
            rgb = images[camera] if images is not None else sim.world.render(cam)[0]
            diffs = []
            if len(scene.bodies) != rec.objects_left:
                diffs.append(f"{len(scene.bodies)} object(s) on the table, recorded {rec.objects_left}")
            elif scene.bodies:
                err = float(translation_error(x[None], scene.all_top_faces())[0] * MM)
                if abs(err - rec.translation_error_mm) > ERROR_TOLERANCE_MM:
                    diffs.append(f"error {err:.1f} mm, recorded {rec.translation_error_mm:.1f} mm")
            replayed = execute_grasp(scene, x, d, m.gripper)
            want = rec.outcome
            if _verdict(replayed) != _verdict(want):
                diffs.append(f"outcome {_outcome_text(replayed)}, recorded {_outcome_text(want)}")
            # Follow the record (declutter's order): what it lifted goes, the scene settles, the lost go.
            if want.success:
                for b in [b for b in scene.bodies if b.slot == want.object_slot]:
                    scene.remove(b)
            scene.step(SETTLE_S)
            lost = sorted(b.slot for b in scene.bodies if scene.com_height(b.body) < LOST_BELOW)
            if lost != sorted(rec.lost):
                diffs.append(f"lost slots {lost}, recorded {sorted(rec.lost)}")
            for b in [b for b in scene.bodies if b.slot in rec.lost]:
                scene.remove(b)
            approach = np.stack([x - APPROACH_DRAWN * d, x])
            contact = None if want.contact_point is None else cam.project(np.asarray([want.contact_point]))[0]
            uv = cam.project(x[None])[0]
            out.append(ReplayedAttempt(rec, rgb, uv, contact, cam.project(approach), replayed, diffs, images, faces))
        final = sim.world.render(cam)[0]
        left = len(scene.bodies)
        tops = np.concatenate([pl.face_corners().reshape(-1, 3) for pl in placements])
        feet = tops * np.array([1.0, 1.0, 0.0])
        grasps = np.asarray([a.x for a in records]).reshape(-1, 3)
        view = _crop(cam.project(np.concatenate([tops, feet, grasps])), cam)
        final_faces = scene.all_top_faces()
        K, E = np.asarray(sim.intrinsics), np.asarray(sim.extrinsics)
    return EpisodeReplay(run, episode, cam, out, final, left, view, final_faces, K, E)


def _crop(uv: np.ndarray, cam: Camera, margin: float = 0.06) -> tuple[float, float, float, float]:
    """(u0, u1, v0, v1) pixel limits around ``uv`` (the spawned objects and the grasps), widened by
    ``margin`` of the image size on every side and to the image's aspect ratio, inside the image."""
    full = np.array([cam.width, cam.height], dtype=np.float64)
    lo, hi = uv.min(axis=0) - margin * full, uv.max(axis=0) + margin * full
    size = hi - lo
    scale = max(size[0] / full[0], size[1] / full[1], 0.25)  # never zoom in more than 4x
    size = np.minimum(scale * full, full)
    centre = np.clip((lo + hi) / 2, size / 2 - 0.5, full - size / 2 - 0.5)
    (u0, v0), (u1, v1) = centre - size / 2, centre + size / 2
    return float(u0), float(u1), float(v0), float(v1)


def strip_name(run: DeclutterRun, episode: int) -> str:
    from .figures import slug

    return f"declutter-episode-{slug(run.path.name)}-episode{episode}.png"


def _panel_title(a: ReplayedAttempt) -> str:
    rec = a.record
    o = rec.outcome
    what = f"lifted {o.object_name}" if o.success else f"failed: {(o.reason or '?').replace('_', ' ')}"
    return f"attempt {rec.attempt}: {what}\nerror {rec.translation_error_mm:.1f} mm (x-y {rec.xy_error_mm:.1f} mm)"


def strip_figure(replay: EpisodeReplay):
    """The matplotlib figure: one panel per attempt (the camera image before it, the grasp marked: green
    lifted, red failed; the line is the last 5 cm of the approach) and a last panel with the table at the end."""
    from .figures import pyplot

    plt = pyplot()
    n = len(replay.attempts) + 1
    cam = replay.camera
    u0, u1, v0, v1 = replay.view
    fig, axes = plt.subplots(1, n, figsize=(3.1 * n, 3.6), squeeze=False, layout="constrained")
    for ax, a in zip(axes[0], replay.attempts, strict=False):
        colour = "lime" if a.record.outcome.success else "red"
        ax.imshow(a.rgb, interpolation="nearest")
        ax.plot(a.approach_uv[:, 0], a.approach_uv[:, 1], "-", color=colour, lw=1.5)
        ax.plot(*a.uv, "o", ms=11, mfc="none", mec=colour, mew=2, gid="grasp")
        ax.plot(*a.uv, "+", ms=7, color=colour, mew=1.5)
        if a.contact_uv is not None:
            ax.plot(*a.contact_uv, "o", ms=3.5, color=colour, mec="black", mew=0.5)
        inside = u0 <= a.uv[0] <= u1 and v0 <= a.uv[1] <= v1
        title = _panel_title(a) + ("" if inside else "\n(grasp outside the drawn view)")
        ax.set_title(title, fontsize=8)
        if a.differences:  # below the image, in red
            text = "REPLAY DIFFERS:\n" + "\n".join(textwrap.fill(t, 44) for t in a.differences)
            ax.set_xlabel(text, fontsize=8, color="firebrick")
    last = axes[0, -1]
    last.imshow(replay.final_rgb, interpolation="nearest")
    last.set_title(f"end of the episode\n{replay.final_left} object(s) left on the table", fontsize=8)
    for ax in axes[0]:
        ax.set_xlim(u0, u1)
        ax.set_ylim(v1, v0)
        ax.set_xticks([])
        ax.set_yticks([])
    r, m = replay.run, replay.run.manifest
    ok = sum(a.record.outcome.success for a in replay.attempts)
    k = replay.first_difference
    check = (
        "replayed in pybullet: every attempt matches the record"
        if k is None
        else f"REPLAY DIFFERS FROM THE RECORD from attempt {replay.attempts[k].record.attempt} on"
    )
    fig.suptitle(
        f"{r.path.name}: {m.task_label}, {r.manifest.model_label}, {m.method_label}, episode {replay.episode} "
        f"(seed {m.episode_seeds[replay.episode]}): {ok}/{len(replay.attempts)} grasps lifted\n"
        f"camera '{cam.name}' before each attempt (cropped to the objects); ring = grasp x (green lifted, "
        f"red failed), line = last {APPROACH_DRAWN * 100:.0f} cm of the approach, dot = first contact; {check}",
        fontsize=9,
    )
    return fig


def episode_strip_figure(replay: EpisodeReplay, out: Path) -> Path:
    from .figures import save_png

    return save_png(strip_figure(replay), out)


def write_strips(runs: list[DeclutterRun], out_dir: Path, *, episode: int = 0, log=print) -> list[Path]:
    """One episode strip per declutter run (episode ``episode``); a replay that differs from its record
    is logged as well as marked on the figure."""
    written: list[Path] = []
    for r in runs:
        replay = replay_episode(r, episode)
        k = replay.first_difference
        if k is not None:
            a = replay.attempts[k]
            log(
                f"warning: the replay of {r.path} episode {episode} differs from its record at attempt "
                f"{a.record.attempt} ({'; '.join(a.differences)}); the strip marks it"
            )
        path = Path(out_dir) / strip_name(r, episode)
        while path in written:  # two runs in folders of the same name
            path = path.with_name(path.stem + "-2.png")
        written.append(episode_strip_figure(replay, path))
    return written
