"""Pydantic models of a dataset version: the generation config and the manifest written next to the shards."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import pydantic
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..common.atomic import fingerprint
from ..common.errors import ValidationError
from ..common.versions import check_version
from ..sim import SimConfig
from .layout import (
    IMAGE_COMPRESSION,
    IMAGE_COMPRESSION_LEVEL,
    NAME_MAX,
    NAME_PATTERN,
    REGENERATE,
    SCHEMA_VERSION,
    SHARD_PATTERN,
)

Task = Literal["single", "multi"]
ObjectSet = Literal["single", "A", "B", "C", "R"]
Split = Literal["train", "test"]

MAX_EPISODES = 1 << 20
"""Upper bound on --episodes; part of the seed scheme (see seeds.py), so it never changes."""


class GenerationConfig(BaseModel):
    """Everything that determines the bytes of a dataset version. Same config -> same shards."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(
        pattern=NAME_PATTERN,
        max_length=NAME_MAX,
        description="Dataset name: the folder under the store, e.g. multi-B-train (letters, digits, '._-').",
    )
    task: Task = Field(description="single: one object per scene; multi: 5-scene removal episodes.")
    set: ObjectSet = Field(
        description="Object set: the paper's single, A, B or C, or R (procedurally randomised objects)."
    )
    split: Split = Field(description="train or test; the split salts the episode seeds (never overlap).")
    seed: int = Field(ge=0, lt=1 << 40, description="Base seed; episode seeds derive from (split, seed, episode).")
    episodes: int = Field(gt=0, le=MAX_EPISODES, description="Number of episodes to simulate.")
    shard_size: int = Field(gt=0, description="Scenes per shard (the last shard may hold fewer).")
    sim: SimConfig = Field(description="Simulator config: image size, renderer, cameras, workspace.")

    @model_validator(mode="after")
    def _consistent(self) -> GenerationConfig:
        if self.task != ("single" if self.set == "single" else "multi"):
            raise ValueError(f"task {self.task!r} does not match set {self.set!r}")
        if self.sim.task != self.task or self.sim.object_set != self.set:
            raise ValueError("sim.task/sim.object_set must equal task/set")
        return self

    @property
    def scenes_per_episode(self) -> int:
        return 1 if self.task == "single" else 5

    @property
    def total_scenes(self) -> int:
        return self.episodes * self.scenes_per_episode

    @property
    def n_shards(self) -> int:
        return -(-self.total_scenes // self.shard_size)

    def fingerprint(self, catalog: list[CatalogEntry] | None = None) -> str:
        """sha256 of the config, the object catalogue (default: the current one) and the schema version.
        Equal fingerprints mean byte-identical shards, so an existing version is reused."""
        from ..sim import SIM_VERSION

        catalog = current_catalog() if catalog is None else catalog
        return fingerprint(
            {
                "schema_version": SCHEMA_VERSION,
                "sim_version": SIM_VERSION,
                "compression": [IMAGE_COMPRESSION, IMAGE_COMPRESSION_LEVEL],
                "config": self.model_dump(mode="json"),
                "catalog": [c.model_dump(mode="json") for c in catalog],
            }
        )


class CatalogEntry(BaseModel):
    """One catalogue object as recorded in the manifest (footprints are ours, so every dataset keeps them)."""

    model_config = ConfigDict(extra="forbid")

    index: int = Field(ge=0, description="Value of obj_shape in the shards.")
    name: str
    shape: str
    height_m: float = Field(gt=0)
    color_rgb: tuple[float, float, float]
    rects_m: list[tuple[float, float, float, float]] = Field(
        description="Disjoint footprint rectangles (x0, y0, x1, y1), object frame, metres."
    )


def current_catalog() -> list[CatalogEntry]:
    from ..sim.catalog import catalog_table

    fields = CatalogEntry.model_fields
    return [CatalogEntry(**{k: v for k, v in row.items() if k in fields}) for row in catalog_table()]


class ShardEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    file: str = Field(pattern=SHARD_PATTERN, description="File name inside the version folder, e.g. shard-00000.h5.")
    scenes: int = Field(ge=1, description="Scenes in this shard.")
    bytes: int = Field(ge=1, description="File size in bytes.")
    sha256: str = Field(pattern=r"^[0-9a-f]{64}$", description="sha256 of the file's bytes.")


class Totals(BaseModel):
    model_config = ConfigDict(extra="forbid")

    scenes: int = Field(ge=1)
    episodes: int = Field(ge=1)
    bytes: int = Field(ge=1)


class DatasetManifest(BaseModel):
    """manifest.json of one dataset version. Written last: its presence marks the version complete."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["dataset"] = "dataset"
    schema_version: int = Field(description="Shard schema version (SCHEMA_VERSION); shards carry it too.")
    generator_version: str = Field(description="graspnerf package version that wrote the shards.")
    name: str = Field(pattern=NAME_PATTERN, max_length=NAME_MAX, description="Dataset name (equals config.name).")
    version: int = Field(ge=1, description="k of v<k>.")
    config_fingerprint: str = Field(description="GenerationConfig.fingerprint(); equal -> version is reused.")
    config: GenerationConfig
    catalog: list[CatalogEntry] = Field(description="The object catalogue the shards were generated with.")
    shards: list[ShardEntry]
    totals: Totals
    created_at: str = Field(description="UTC ISO time; only here, never inside a shard (determinism).")

    @model_validator(mode="after")
    def _consistent(self) -> DatasetManifest:
        if self.name != self.config.name:
            raise ValueError(f"name {self.name!r} differs from config.name {self.config.name!r}")
        if sum(s.scenes for s in self.shards) != self.totals.scenes:
            raise ValueError("totals.scenes differs from the sum of the shards' scenes")
        if self.totals.scenes != self.config.total_scenes:
            raise ValueError(f"totals.scenes {self.totals.scenes} != episodes x scenes per episode")
        if sum(s.bytes for s in self.shards) != self.totals.bytes:
            raise ValueError("totals.bytes differs from the sum of the shards' bytes")
        if self.totals.episodes != self.config.episodes:
            raise ValueError("totals.episodes differs from config.episodes")
        return self

    @property
    def dataset_fingerprint(self) -> str:
        """sha256 over the shard hashes, in order: the content identity used for lineage."""
        return fingerprint([s.sha256 for s in self.shards])


def _first_error(exc: pydantic.ValidationError) -> str:
    err = exc.errors()[0]
    where = ".".join(str(p) for p in err["loc"]) or "(top level)"
    return f"field {where}: {err['msg']}"


def load_manifest(path: Path) -> DatasetManifest:
    """Read and validate manifest.json; any problem becomes a ValidationError naming file and field."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise ValidationError(f"{path}: manifest.json is missing", hint="not a complete dataset version") from exc
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValidationError(f"{path}: not valid JSON ({exc})", hint="regenerate the dataset") from exc
    if not isinstance(raw, dict):
        raise ValidationError(f"{path}: the manifest is not a JSON object", hint="the manifest is malformed")
    version = raw.get("schema_version")
    if "schema_version" in raw and (type(version) is not int):
        raise ValidationError(
            f"{path}: field schema_version must be an integer, got {json.dumps(version)[:40]}",
            hint="the manifest is malformed",
        )
    if "schema_version" in raw:
        check_version(version, SCHEMA_VERSION, what=str(path), rerun=REGENERATE)
    try:
        return DatasetManifest.model_validate(raw)
    except pydantic.ValidationError as exc:
        raise ValidationError(f"{path}: {_first_error(exc)}", hint="the manifest is malformed") from exc
