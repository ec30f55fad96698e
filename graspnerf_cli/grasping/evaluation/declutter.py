"""`graspnerf declutter`: closed-loop clutter removal with executed suction grasps (VGN's protocol).

Each episode spawns the objects of the task's first scene, drawn by the same generator and episode seeds
as the test split of `gen-scenes` (so episode e is test episode e of `gen-scenes --split test --seed S`),
as dynamic bodies. Then, until the table is clear or ``max_failures`` consecutive attempts failed:
render the three cameras, choose a grasp (``optimize_observation``, the code `optimize` runs, top-1 of
the last recorded step; or the oracle), execute it (sim/execute.py), remove the lifted object, and let
the scene settle. The run folder holds attempts.jsonl (one AttemptRecord per grasp) and manifest.json
(DeclutterManifest, written last).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ... import __version__
from ...common.atomic import fingerprint, write_text_atomic
from ...common.errors import UsageError
from ...common.runs import run_path, runs_root
from ...common.stage import StageResult, StageRun, manifest_doc, run_stage
from ...sim.config import SimConfig
from ...sim.gripper import GripperConfig
from ..lineage import TASK_LABELS, ModelLineage, read_lineage
from ..search.config import OptimizeConfig
from .declutter_manifest import (
    ATTEMPTS_FILE,
    SCHEMA_VERSION,
    AttemptRecord,
    DeclutterManifest,
    DeclutterSummary,
    EpisodeSummary,
)
from .metrics import MM, seals, translation_error

if TYPE_CHECKING:  # pybullet: imported by a run with work to do only
    from ...sim.physics import PhysicsScene

SETTLE_S = 0.5  # simulated seconds after every attempt, so released or pushed objects come to rest
LOST_BELOW = -0.05  # an object whose centre of mass is this far below the table top has fallen off
ATTEMPT_SEED_STRIDE = 1000  # optimiser seed of attempt k of episode e: config.seed + 1000 e + k


def oracle_grasp(scene: PhysicsScene) -> np.ndarray:
    """The centre of a top face: of the highest face on the table (largest area among equals)."""
    quads = scene.all_top_faces()
    centres = quads.mean(axis=1)
    edges1, edges2 = quads[:, 1] - quads[:, 0], quads[:, 3] - quads[:, 0]
    area = np.linalg.norm(np.cross(edges1, edges2), axis=-1)
    best = max(range(len(quads)), key=lambda i: (round(float(centres[i, 2]), 6), float(area[i])))
    return centres[best]


def default_declutter_dir(model_dir: Path | None, object_set: str, method: str, views: int) -> Path:
    """$GRASPNERF_RUNS (default runs)/declutter/<model folder or oracle>--<set>--<method>-<views>v."""
    name = "oracle" if model_dir is None else Path(model_dir).resolve().name
    return run_path(runs_root() / "declutter", f"{name}--{object_set}--{method}-{views}v")


@dataclass
class DeclutterRequest:
    """What `graspnerf declutter` was asked to do (the CLI fills it; usable from Python)."""

    model: Path | None  # the grasp model run folder; None for the oracle
    object_set: str
    episodes: int
    method: str  # an optimiser method, or "oracle"
    config: OptimizeConfig
    seed: int = 0
    max_failures: int = 2
    image_size: tuple[int, int] = (128, 160)
    out: Path | None = None
    preset: str = "cpu"
    gripper: GripperConfig | None = None
    force: bool = False
    device: str = "auto"
    log: Callable[[str], None] = print


def declutter(req: DeclutterRequest) -> StageResult:
    """Run ``req.episodes`` clutter-removal episodes; returns a `StageResult` ("done" or "skipped"; common/stage.py)."""
    plan = _plan(req)

    def skipped(run) -> None:
        req.log(f"declutter: {run} is up to date (same model, method, config and seeds); skipped (--force redoes it)")

    # setup: the simulator and the model (pybullet, torch), a model that does not fit refused before the folder
    return run_stage(
        plan.out, plan.fp, kind="declutter", manifest=DeclutterManifest, done="done",
        setup=lambda: _Episodes(plan, req.device), body=lambda sr: sr.setup.run(sr, req.log),
        describe=manifest_doc, force=req.force, on_skip=skipped,
    )  # fmt: skip


@dataclass
class _Plan:
    """A declutter run as decided before any simulator or model exists: its configs, seeds and fingerprint."""

    req: DeclutterRequest
    cfg: OptimizeConfig | None  # None: the oracle
    sim_cfg: SimConfig
    gripper: GripperConfig
    lineage: ModelLineage | None  # None: the oracle
    seeds: list[int]
    out: Path
    fp: str


def _plan(req: DeclutterRequest) -> _Plan:
    from ...data.seeds import episode_seed

    model_dir, object_set, episodes, method, cfg = req.model, req.object_set, req.episodes, req.method, req.config
    _check_counts(episodes, req.max_failures, req.seed)
    oracle = method == "oracle"
    views = cfg.views
    if oracle:
        cfg = None
    elif model_dir is None:
        raise UsageError(f"--method {method} needs --model", hint="pass a grasp model run, or --method oracle")
    else:
        cfg = cfg.model_copy(update={"method": method})
    sim_cfg = _sim_config(object_set, req.image_size)
    gripper = req.gripper or GripperConfig()
    lineage = None if oracle else read_lineage(Path(model_dir))
    seeds = [episode_seed("test", req.seed, e) for e in range(episodes)]
    out = (
        default_declutter_dir(None if oracle else model_dir, object_set, method, views)
        if req.out is None
        else Path(req.out)
    )
    fp = fingerprint(
        {
            "schema": SCHEMA_VERSION, "model": None if lineage is None else lineage.fingerprint, "method": method,
            "views": views, "set": object_set, "episode_seeds": seeds, "max_failures": req.max_failures,
            "config": None if cfg is None else cfg.model_dump(mode="json"), "sim": sim_cfg.model_dump(mode="json"),
            "gripper": gripper.model_dump(mode="json"),
        }
    )  # fmt: skip
    return _Plan(req, cfg, sim_cfg, gripper, lineage, seeds, out, fp)


class _Episodes:
    """The simulator and the grasp chooser of a run with work to do, and the episodes they run."""

    def __init__(self, plan: _Plan, device: str):
        from ...sim import Simulator

        self.plan = plan
        self.sim = Simulator(plan.sim_cfg)
        try:
            self.choose, self.dev = _chooser(
                plan.req.model, plan.cfg, self.sim, device
            )  # a model that does not fit fails here
        except BaseException:
            self.sim.close()
            raise

    def __enter__(self) -> _Episodes:
        return self

    def __exit__(self, *exc: object) -> None:
        self.sim.close()

    def run(self, sr: StageRun, log: Callable[[str], None]) -> DeclutterManifest:
        from ...sim.tasks import sample_episode

        p, req, cfg = self.plan, self.plan.req, self.plan.cfg
        d = np.asarray((0.0, 0.0, -1.0) if cfg is None else cfg.direction, dtype=np.float64)
        d = d / np.linalg.norm(d)
        t_run = time.perf_counter()
        records, per_episode = [], []
        for e, ep_seed in enumerate(p.seeds):
            placements = sample_episode(p.sim_cfg, ep_seed, e)[0].placements
            ep_records, ep_summary = _run_episode(
                self.sim, placements, e, ep_seed, self.choose, d, cfg, p.gripper, req.max_failures, log
            )
            records.extend(ep_records)
            per_episode.append(ep_summary)
        write_text_atomic(sr.run.path / ATTEMPTS_FILE, "".join(r.model_dump_json() + "\n" for r in records))
        manifest = DeclutterManifest(
            graspnerf_version=__version__, fingerprint=p.fp,
            created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"), model=p.lineage,
            method=req.method, views=req.config.views, preset=req.preset, task_label=TASK_LABELS[req.object_set],
            object_set=req.object_set, seed=req.seed, episodes=req.episodes, episode_seeds=p.seeds,
            max_failures=req.max_failures, config=cfg, sim=p.sim_cfg, gripper=p.gripper,
            summary=summarise(records, per_episode), device=self.dev, wall_time_s=time.perf_counter() - t_run,
        )  # fmt: skip
        return sr.finish(manifest)  # type: ignore[return-value]


def _sim_config(object_set: str, image_size: tuple[int, int]) -> SimConfig:
    import pydantic

    try:
        return SimConfig.for_set(object_set, image_size=tuple(image_size))
    except pydantic.ValidationError as exc:
        raise UsageError(f"--image-size/--set: {exc.errors()[0]['msg']}") from exc


def _check_counts(episodes: int, max_failures: int, seed: int) -> None:
    from ...data.manifest import MAX_EPISODES

    if episodes < 1 or episodes > MAX_EPISODES:
        raise UsageError(f"--episodes must be in 1..{MAX_EPISODES}, got {episodes}")
    if max_failures < 1:
        raise UsageError(f"--max-failures must be at least 1, got {max_failures}")
    if not 0 <= seed < 1 << 40:
        raise UsageError(f"--seed must be in [0, 2^40), got {seed}")


def _chooser(model_dir, cfg, sim, device: str):
    """(choose(scene, rgb, seed) -> (x, score), device name): the oracle, or the model's optimiser on
    the simulator's calibration and workspace. A model of another image size is refused here."""
    if cfg is None:
        return (lambda scene, rgb, seed: (oracle_grasp(scene), None)), "cpu"
    from ...common.torch_utils import pick_device
    from ...inference.load import load_grasp_model
    from ..search.checks import check_query, check_views
    from ..search.predict import optimize_observation

    dev = pick_device(device)
    model, _ = load_grasp_model(Path(model_dir), dev)
    sim_cfg = sim.config
    K, E = sim.intrinsics, sim.extrinsics
    workspace = sim_cfg.workspace.arrays()
    if model.image_size is not None and tuple(model.image_size) != tuple(sim_cfg.image_size):
        h, w = model.image_size
        raise UsageError(
            f"the model was trained on {h}x{w} images but the simulator renders "
            f"{sim_cfg.image_size[0]}x{sim_cfg.image_size[1]}",
            hint=f"pass --image-size {h}x{w}",
        )
    check_views(cfg, len(sim_cfg.cameras), "the simulator")
    check_query(model, cfg, workspace)

    def choose(scene, rgb, seed):
        depth = scene.render_depth() if model.needs_depth else None  # the Transporter's heightmap
        res = optimize_observation(model, rgb, K, E, workspace, cfg, seed=seed, depth=depth)
        top = res.records[cfg.record[-1]]
        return np.asarray(top.positions[0], dtype=np.float64), float(top.scores[0])

    return choose, str(dev)


def _run_episode(sim, placements, e, ep_seed, choose, d, cfg, gripper, max_failures, log):
    from ...sim.execute import execute_grasp
    from ...sim.physics import PhysicsScene

    scene = PhysicsScene(sim, placements)
    records: list[AttemptRecord] = []
    failures = removed = successes = lost_total = 0
    attempt = 0
    while scene.bodies and failures < max_failures:
        t0 = time.perf_counter()
        rgb = scene.render_rgb()
        faces = scene.object_top_faces()  # per object for the seal, joined for the errors
        quads = np.concatenate(faces, axis=0)
        att_seed = None if cfg is None else cfg.seed + ATTEMPT_SEED_STRIDE * e + attempt
        x, score = choose(scene, rgb, att_seed)
        err = float(translation_error(x[None], quads)[0] * MM)
        flat = quads.copy()
        flat[..., 2] = 0.0
        xy_err = float(translation_error(np.array([[x[0], x[1], 0.0]]), flat)[0] * MM)
        sealed = bool(seals(x[None], faces, gripper.cup_radius, reach=(gripper.overshoot, gripper.pregrasp))[0])
        t1 = time.perf_counter()
        left = len(scene.bodies)
        outcome = execute_grasp(scene, x, d, gripper)
        shape = None
        if outcome.object_slot is not None:
            touched = next(b for b in scene.bodies if b.slot == outcome.object_slot)
            shape = touched.placement.shape
            if outcome.success:
                scene.remove(touched)
        scene.step(SETTLE_S)
        lost = [b.slot for b in list(scene.bodies) if scene.com_height(b.body) < LOST_BELOW]
        for b in [b for b in scene.bodies if b.slot in lost]:
            scene.remove(b)
        lost_total += len(lost)
        if outcome.success:
            successes += 1
            removed += 1
            failures = 0
        else:
            failures += 1
        records.append(
            AttemptRecord(
                episode=e, attempt=attempt, objects_left=left, seed=att_seed, x=x.tolist(), d=d.tolist(),
                score=score, translation_error_mm=err, xy_error_mm=xy_err, outcome=outcome, seals=sealed,
                object_shape=shape, lost=lost,
                optimize_s=t1 - t0, execute_s=time.perf_counter() - t1,
            )
        )  # fmt: skip
        what = "success" if outcome.success else f"failed: {outcome.reason}"
        log(f"declutter: episode {e} attempt {attempt}: {what} (error {err:.1f} mm, {left} object(s) on the table)")
        attempt += 1
    summary = EpisodeSummary(
        episode=e, seed=ep_seed, spawned=len(placements), removed=removed, attempts=attempt, successes=successes,
        lost=lost_total,
    )  # fmt: skip
    return records, summary


def summarise(records: list[AttemptRecord], episodes: list[EpisodeSummary]) -> DeclutterSummary:
    attempts = len(records)
    successes = sum(r.outcome.success for r in records)
    spawned = sum(e.spawned for e in episodes)
    removed = sum(e.removed for e in episodes)

    def mean(values) -> float:
        values = list(values)
        return float(np.mean(values)) if values else 0.0

    counts = seal_counts(records)
    return DeclutterSummary(
        episodes=len(episodes),
        objects_spawned=spawned,
        objects_removed=removed,
        attempts=attempts,
        successes=successes,
        grasp_success_rate=successes / attempts if attempts else 0.0,
        declutter_rate=removed / spawned if spawned else 0.0,
        attempts_per_object=attempts / removed if removed else None,
        failures=dict(sorted(Counter(r.outcome.reason for r in records if not r.outcome.success).items())),
        mean_translation_error_mm=mean(r.translation_error_mm for r in records) if records else float("nan"),
        seal_counts=counts,
        seal_agreement=None if not counts else (counts["sealed_success"] + counts["unsealed_failure"]) / attempts,
        seconds_per_attempt=mean(r.optimize_s + r.execute_s for r in records),
        optimize_seconds_per_attempt=mean(r.optimize_s for r in records),
        execute_seconds_per_attempt=mean(r.execute_s for r in records),
        per_episode=episodes,
    )


def seal_counts(records: list[AttemptRecord]) -> dict[str, int] | None:
    """Attempts by geometric seal and executed outcome; None unless every attempt carries a seal flag."""
    if not records or any(r.seals is None for r in records):
        return None
    counts = Counter(
        f"{'sealed' if r.seals else 'unsealed'}_{'success' if r.outcome.success else 'failure'}" for r in records
    )
    return {k: counts.get(k, 0) for k in ("sealed_success", "sealed_failure", "unsealed_success", "unsealed_failure")}


def read_attempts(run_dir: Path) -> list[AttemptRecord]:
    """The run's attempts.jsonl, or its compressed attempts.jsonl.gz (common/jsonl.py)."""
    from ...common.jsonl import read_jsonl_lines

    return [AttemptRecord.model_validate_json(line) for line in read_jsonl_lines(Path(run_dir) / ATTEMPTS_FILE)]


def summary_lines(m: DeclutterManifest) -> list[str]:
    s = m.summary
    who = "oracle" if m.model is None else f"{m.model.head} / {m.model.backbone}"
    apo = "-" if s.attempts_per_object is None else f"{s.attempts_per_object:.2f}"
    fails = ", ".join(f"{k} {v}" for k, v in s.failures.items()) or "none"
    return [
        f"{m.task_label} | {who} | {m.method} | {m.views}-view(s) | {m.episodes} episode(s), seed {m.seed}",
        f"  GSR {s.grasp_success_rate:.1%} ({s.successes}/{s.attempts}) | DR {s.declutter_rate:.1%} "
        f"({s.objects_removed}/{s.objects_spawned}) | attempts per object {apo}",
        f"  failures: {fails} | mean translation error {s.mean_translation_error_mm:.1f} mm | "
        f"{s.seconds_per_attempt:.2f} s per attempt ({s.optimize_seconds_per_attempt:.2f} s choosing)",
    ] + ([] if s.seal_agreement is None else [
        f"  geometric seal against execution: agreement {s.seal_agreement:.1%} | sealed: "
        f"{s.seal_counts['sealed_success']} succeeded, {s.seal_counts['sealed_failure']} failed | not sealed: "
        f"{s.seal_counts['unsealed_success']} succeeded, {s.seal_counts['unsealed_failure']} failed"
    ])  # fmt: skip
