"""DeclutterManifest: what a clutter-removal run folder holds (`graspnerf declutter`), and its attempts."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ...common.run_manifest import StageManifest
from ...sim.config import SimConfig
from ...sim.gripper import GraspOutcome, GripperConfig
from ..lineage import PICK_HEAD, ModelLineage
from ..search.config import OptimizeConfig

SCHEMA_VERSION = 1
ATTEMPTS_FILE = "attempts.jsonl"
DeclutterMethod = Literal["gradient", "random", "cem", "oracle"]


class AttemptRecord(BaseModel):
    """One line of attempts.jsonl: one executed grasp."""

    model_config = ConfigDict(extra="forbid")

    episode: int
    attempt: int = Field(description="attempt number within the episode, from 0")
    objects_left: int = Field(description="objects on the table before this attempt")
    seed: int | None = Field(None, description="seed of the optimiser's initial candidates (None: oracle)")
    x: list[float] = Field(description="grasp position executed (top-1), world frame, m")
    d: list[float] = Field(description="approach direction")
    score: float | None = Field(None, description="Θ of the executed grasp (None: oracle)")
    translation_error_mm: float = Field(description="distance from x to the top faces on the table at that moment")
    xy_error_mm: float = Field(description="the same distance in x-y only (top faces projected onto the table)")
    outcome: GraspOutcome
    seals: bool | None = Field(
        None,
        description="the geometric seal metric of x against the top faces on the table at that moment "
        "(grasping.evaluation.metrics.seals, with this run's gripper): a check of the metric against the executed outcome; "
        "None in runs made before it was recorded",
    )
    object_shape: int | None = Field(None, description="catalogue index of the object touched")
    lost: list[int] = Field(default_factory=list, description="slots of objects that fell off the table")
    optimize_s: float = Field(description="seconds to render the three cameras and choose the grasp")
    execute_s: float = Field(description="seconds to simulate the grasp and let the scene settle")


class EpisodeSummary(BaseModel):
    model_config = ConfigDict(extra="forbid")

    episode: int
    seed: int = Field(description="episode seed: the test split's seed scheme of gen-scenes")
    spawned: int
    removed: int
    attempts: int
    successes: int
    lost: int = Field(0, description="objects that left the table without being grasped")


class DeclutterSummary(BaseModel):
    model_config = ConfigDict(extra="forbid")

    episodes: int
    objects_spawned: int
    objects_removed: int
    attempts: int
    successes: int
    grasp_success_rate: float = Field(description="GSR = successes / attempts")
    declutter_rate: float = Field(description="DR = objects removed / objects spawned")
    attempts_per_object: float | None = Field(description="attempts per removed object (None: none removed)")
    failures: dict[str, int] = Field(description="failed attempts by reason")
    mean_translation_error_mm: float
    seal_counts: dict[str, int] | None = Field(
        None,
        description="attempts by geometric seal and executed outcome: sealed_success, sealed_failure, "
        "unsealed_success, unsealed_failure (None: attempts without seal flags)",
    )
    seal_agreement: float | None = Field(
        None, ge=0, le=1, description="share of attempts whose geometric seal equals their executed success"
    )
    seconds_per_attempt: float = Field(description="render + choose + execute, mean over attempts")
    optimize_seconds_per_attempt: float
    execute_seconds_per_attempt: float
    per_episode: list[EpisodeSummary]


class DeclutterManifest(StageManifest):
    """manifest.json of a declutter run: the model by lineage (None for the oracle), the method, the
    resolved configs (optimiser, simulator, gripper), the seeds and the summary. Attempts: attempts.jsonl."""

    kind: Literal["declutter"] = "declutter"
    schema_version: int = SCHEMA_VERSION
    fingerprint: str = Field(description="sha256 over model, method, configs and seeds: skip-if-identical")
    model: ModelLineage | None = Field(description="the grasp model; None for the oracle")
    method: DeclutterMethod
    views: Literal[1, 3]
    preset: str
    task_label: str = Field(description="Table 1 row of the task: so, mo-A, mo-B, mo-C")
    object_set: Literal["single", "A", "B", "C"]
    seed: int = Field(description="base seed of the episodes (gen-scenes --seed, test split)")
    episodes: int
    episode_seeds: list[int]
    max_failures: int = Field(description="an episode ends after this many consecutive failed attempts")
    config: OptimizeConfig | None = Field(description="the optimiser's config; None for the oracle")
    sim: SimConfig
    gripper: GripperConfig
    attempts_file: str = ATTEMPTS_FILE
    summary: DeclutterSummary
    device: str
    wall_time_s: float = Field(ge=0)

    @property
    def model_label(self) -> str:
        """The grasp model as the report's tables and strips name it."""
        m = self.model
        return "oracle" if m is None else f"{m.head} / {m.backbone} ({m.name})"

    @property
    def method_label(self) -> str:
        """The method as the report names it: the Transporter ranks its own cells, whatever ``method`` says."""
        return "transporter" if self.model is not None and self.model.head == PICK_HEAD else self.method
