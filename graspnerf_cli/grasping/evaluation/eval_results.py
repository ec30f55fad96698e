"""An eval run's scene results: the translation errors and seals of each scene's records, their summary
over the scenes, and the journal line a finished scene is kept as (grasping/evaluation/evaluate.py writes them)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ...common.errors import DataCorruptionError, ValidationError
from ...sim.gripper import GripperConfig
from ..search.config import OptimizeConfig
from .eval_manifest import RESULTS_FILE, ErrorStats, EvalSummary, RecordResult, SceneResult, StepSummary
from .metrics import MM, best_and_lowest, scene_faces, seals, signed_height, translation_error

if TYPE_CHECKING:
    from ..search.result import OptimizationResult


def error_stats(errors_mm: Sequence[float]) -> ErrorStats:
    e = np.asarray(errors_mm, dtype=np.float64)
    if e.size == 0:
        return ErrorStats(n=0, mean_mm=float("nan"), median_mm=float("nan"), under_5mm=0.0, under_10mm=0.0)
    return ErrorStats(
        n=int(e.size),
        mean_mm=float(e.mean()),
        median_mm=float(np.median(e)),
        under_5mm=float((e < 5.0).mean()),
        under_10mm=float((e < 10.0).mean()),
    )


def scene_result(index: int, scene, quads: np.ndarray, res: OptimizationResult) -> SceneResult:
    """Translation errors and seals of one scene's records, through the same metric code for every method.

    The seal assumes `execute`'s gripper (`GripperConfig`'s defaults): its cup radius, and how far above
    and below x its guarded move reaches."""
    g = GripperConfig()
    faces = scene_faces(scene)
    records = {}
    for step, rec in sorted(res.records.items()):
        err = translation_error(rec.positions, quads) * MM
        best, low = best_and_lowest(err)
        records[str(step)] = RecordResult(
            positions=rec.positions.tolist(),
            scores=rec.scores.tolist(),
            errors_mm=err.tolist(),
            best_success_mm=best,
            lowest_from_5_mm=low,
            best_height_mm=float(signed_height(rec.positions[:1], quads)[0] * MM),
            seals=seals(rec.positions, faces, g.cup_radius, reach=(g.overshoot, g.pregrasp)).tolist(),
        )
    uniform = float(translation_error(res.initial, quads).mean() * MM) if res.initial is not None else float("nan")
    return SceneResult(
        scene=index,
        episode=int(scene.episode),
        step=int(scene.step),
        objects=int(scene.obj_count),
        records=records,
        random_candidate_mm=uniform,
        evaluations=res.evaluations,
        quads=quads.tolist(),
        trajectory=None if res.trajectory is None else res.trajectory.tolist(),
        trajectory_scores=None if res.trajectory_scores is None else res.trajectory_scores.tolist(),
    )


def _mean(values: Sequence[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if known else None


def _abs(v: float | None) -> float | None:
    return None if v is None else abs(v)


def _share(flags: Sequence[bool | None]) -> float | None:
    known = [bool(f) for f in flags if f is not None]
    return float(np.mean(known)) if known else None


def summarise(results: list[SceneResult], cfg: OptimizeConfig, seconds: Sequence[float]) -> EvalSummary:
    def seal_flags(s: int, pick) -> list[bool | None]:
        return [None if not r.records[str(s)].seals else pick(r.records[str(s)].seals) for r in results]

    steps = [
        StepSummary(
            step=s,
            best_success=error_stats([r.records[str(s)].best_success_mm for r in results]),
            lowest_from_5=error_stats([r.records[str(s)].lowest_from_5_mm for r in results]),
            best_height_mean_mm=_mean([r.records[str(s)].best_height_mm for r in results]),
            best_height_abs_mm=_mean([_abs(r.records[str(s)].best_height_mm) for r in results]),
            seal_rate=_share(seal_flags(s, lambda f: f[0])),
            seal_rate_of_5=_share(seal_flags(s, any)),
        )
        for s in cfg.record
    ]
    return EvalSummary(
        steps=steps,
        random_candidate=error_stats([r.random_candidate_mm for r in results]),
        theta_evaluations_per_scene=max((r.evaluations for r in results), default=0),
        seconds_per_scene=float(np.mean(seconds)) if len(seconds) else 0.0,
        seal_radius_mm=GripperConfig().cup_radius * MM if steps and steps[-1].seal_rate is not None else None,
    )


def read_results(run_dir: Path) -> list[SceneResult]:
    """The run's results.jsonl, or its compressed results.jsonl.gz (common/jsonl.py)."""
    from ...common.jsonl import read_jsonl_lines

    path = Path(run_dir) / RESULTS_FILE
    try:
        lines = read_jsonl_lines(path, hint="re-run `graspnerf evaluate --force` into that run folder")
    except FileNotFoundError as exc:
        raise ValidationError(f"eval run {run_dir} has no {RESULTS_FILE}", hint="re-run `graspnerf evaluate`") from exc
    return [SceneResult.model_validate_json(line) for line in lines]


_RESULT_KEY = ', "result": '


def journal_entry(r: SceneResult, seconds: float) -> str:
    """One journal line of a finished scene: its index, its seconds and its results.jsonl line, verbatim."""
    return f'{{"scene": {r.scene}, "seconds": {json.dumps(seconds)}{_RESULT_KEY}{r.model_dump_json()}}}'


def parse_journal_entry(line: str, path: Path, number: int) -> tuple[SceneResult, str, float]:
    """(result, its exact results.jsonl line, seconds) of a journal line that `journal_entry` wrote."""
    try:
        entry = json.loads(line)
        scene, seconds = entry["scene"], float(entry["seconds"])
        cut = line.index(_RESULT_KEY) + len(_RESULT_KEY)
        raw = line[cut:-1]
        result = SceneResult.model_validate_json(raw)
        if not isinstance(scene, int) or result.scene != scene:
            raise ValueError("the scene index and the result disagree")
    except (KeyError, TypeError, ValueError) as exc:  # pydantic's ValidationError is a ValueError
        raise DataCorruptionError(
            f"{path} line {number} is not a finished scene of evaluate: {str(exc).splitlines()[0][:120]}",
            hint="delete the file or pass --force to start over",
        ) from exc
    return result, raw, seconds
