"""EvalManifest: what an eval run folder holds (`graspnerf evaluate`), and its per-scene records."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ...common.run_manifest import StageManifest
from ..lineage import DatasetInfo, ModelLineage
from ..search.config import OptimizeConfig

SCHEMA_VERSION = 2  # 2: per-scene seconds moved from results.jsonl to timings.jsonl
RESULTS_FILE = "results.jsonl"
TIMINGS_FILE = "timings.jsonl"


class ErrorStats(BaseModel):
    """Translation errors over the evaluated scenes, millimetres."""

    model_config = ConfigDict(extra="forbid")

    n: int = Field(ge=0)
    mean_mm: float
    median_mm: float
    under_5mm: float = Field(ge=0, le=1, description="share of scenes with an error below 5 mm")
    under_10mm: float = Field(ge=0, le=1, description="share of scenes with an error below 10 mm")


class StepSummary(BaseModel):
    model_config = ConfigDict(extra="forbid")

    step: int
    best_success: ErrorStats = Field(description="error of the top-1 candidate by Θ")
    lowest_from_5: ErrorStats = Field(description="lowest error among the top-k (k = 5) candidates")
    best_height_mean_mm: float | None = Field(
        None, description="mean signed height of the top-1 over its nearest top face (+ above, - below)"
    )
    best_height_abs_mm: float | None = Field(None, description="mean |height| of the top-1 over its nearest top face")
    seal_rate: float | None = Field(
        None, ge=0, le=1, description="share of scenes whose top-1 seals: the cup's disc lies on one top face"
    )
    seal_rate_of_5: float | None = Field(
        None, ge=0, le=1, description="share of scenes where at least one of the top-k (k = 5) seals"
    )


class EvalSummary(BaseModel):
    model_config = ConfigDict(extra="forbid")

    steps: list[StepSummary]
    random_candidate: ErrorStats = Field(description="mean error of a uniformly random candidate, per scene")
    theta_evaluations_per_scene: int
    seconds_per_scene: float
    seal_radius_mm: float | None = Field(None, description="the cup radius the seal rates were computed with")


class EvalManifest(StageManifest):
    """manifest.json of an eval run: the model and dataset by reference and fingerprint, the
    method and objective, the resolved config, and the summary. Per-scene results: results.jsonl."""

    kind: Literal["eval"] = "eval"
    schema_version: int = SCHEMA_VERSION
    fingerprint: str = Field(description="sha256 over model, dataset, scenes and config: skip-if-identical")
    model: ModelLineage
    dataset: DatasetInfo
    task_label: str = Field(description="Table 1 row: so, mo-A, mo-B, mo-C")
    method: Literal["gradient", "random", "cem"]
    views: Literal[1, 3]
    preset: str
    config: OptimizeConfig
    scenes: list[int]
    results_file: str = RESULTS_FILE
    timings_file: str = Field(
        TIMINGS_FILE, description="per-scene seconds, kept apart so results.jsonl is reproducible"
    )
    summary: EvalSummary
    device: str
    precision_reason: str = Field("", description="why config.precision was chosen (auto: the hardware's bf16 support)")
    world_size: int = Field(1, ge=1, description="processes the scenes were split over (torchrun)")
    wall_time_s: float = Field(ge=0)


class RecordResult(BaseModel):
    """One recorded step of one scene, best first."""

    model_config = ConfigDict(extra="forbid")

    positions: list[list[float]] = Field(description="(k, 3) world-frame x of the top-k by Θ")
    scores: list[float]
    errors_mm: list[float]
    best_success_mm: float
    lowest_from_5_mm: float
    best_height_mm: float | None = Field(None, description="top-1's signed height over its nearest top face")
    seals: list[bool] | None = Field(
        None,
        description="for each of the top-k: a suction cup sent straight down through x seals, its disc entirely "
        "on one top face that the guarded move reaches (grasping.evaluation.metrics.seals)",
    )


class SceneResult(BaseModel):
    """One line of results.jsonl: a pure function of model, scene and config (no timings), so the same
    evaluation gives the same bytes however it is split over processes."""

    model_config = ConfigDict(extra="forbid")

    scene: int
    episode: int
    step: int = Field(description="removal step in the episode")
    objects: int
    records: dict[str, RecordResult] = Field(description="by optimisation step ('8', '12', '16')")
    random_candidate_mm: float
    evaluations: int
    quads: list[list[list[float]]] = Field(description="(Q, 4, 3) ground-truth top-face quads, for figures")
    trajectory: list[list[list[float]]] | None = Field(None, description="(S+1, k, 3) of the final top-k")
    trajectory_scores: list[list[float]] | None = None
