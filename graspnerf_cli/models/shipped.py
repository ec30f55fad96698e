"""The grasp models that ship as package data, by name.

Each is a finished grasp-model run folder under ``graspnerf_cli/models/<name>/`` (``manifest.json``
and ``weights.safetensors``, as `graspnerf transfer` writes them) plus ``card.json``: how it was made
and what it scored, with the sha256 of both files. `resolve_model` turns a ``--model`` value into a
run folder: nothing given -> the default shipped model (one log line says so); a shipped name ->
its folder, verified byte for byte; anything else -> that path.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field
from pydantic import ValidationError as PydanticValidationError

from ..common.atomic import sha256_file
from ..common.errors import DataCorruptionError, UsageError

PACKAGE_DIR = Path(__file__).resolve().parent
SHIPPED = ("general",)
DEFAULT_MODEL = "general"
CARD = "card.json"
FILES = ("manifest.json", "weights.safetensors")


class ShippedCard(BaseModel):
    """What a shipped model is, how it was made and what it measured (written by pipelines/ship_model.py)."""

    model_config = ConfigDict(extra="forbid")

    name: str
    description: str
    sha256: dict[str, str] = Field(description="file name -> sha256 of the run's files, checked on load")
    made_with: list[str] = Field(description="the commands that made the run, in order")
    datasets: list[str] = Field(description="refs of every dataset the model or its backbone was trained on")
    commit: str = Field(description="the commit the run was made at")
    date: str
    hardware: str
    test: dict[str, dict[str, float]] = Field(
        default_factory=dict,
        description="task -> {best_success_mm, lowest_from_5_mm, mean_abs_height_mm} on the test scenes",
    )
    note: str = ""
    lineage: dict[str, Any] = Field(
        default_factory=dict,
        description="the model's lineage as `evaluate` records it, read where its datasets and backbone existed",
    )


def shipped_dir(name: str) -> Path:
    return PACKAGE_DIR / name


def read_card(name: str, folder: Path | None = None) -> ShippedCard:
    folder = folder or shipped_dir(name)
    path = folder / CARD
    if not path.is_file():
        raise UsageError(
            f"the shipped model '{name}' is not installed ({path} is missing)",
            hint="reinstall graspnerf, or pass --model RUN (a `graspnerf transfer` run folder)",
        )
    try:
        return ShippedCard.model_validate(json.loads(path.read_text(encoding="utf-8")))
    except (json.JSONDecodeError, UnicodeDecodeError, PydanticValidationError) as exc:
        raise DataCorruptionError(f"{path} is not a valid model card: {exc}", hint="reinstall graspnerf") from exc


def verify_shipped(name: str, folder: Path | None = None) -> ShippedCard:
    """The card of shipped model ``name`` after checking that its files are the ones it was shipped with."""
    folder = folder or shipped_dir(name)
    card = read_card(name, folder)
    for file in FILES:
        path = folder / file
        if not path.is_file():
            raise DataCorruptionError(f"shipped model '{name}': {path} is missing", hint="reinstall graspnerf")
        if sha256_file(path) != card.sha256.get(file):
            raise DataCorruptionError(
                f"shipped model '{name}': {path} does not match the sha256 it was shipped with",
                hint="the file was changed or damaged; reinstall graspnerf",
            )
    return card


def shipped_models() -> list[tuple[str, Path, ShippedCard | None]]:
    """(name, folder, card or None when not installed) of every shipped model."""
    out = []
    for name in SHIPPED:
        folder = shipped_dir(name)
        card = read_card(name, folder) if (folder / CARD).is_file() else None
        out.append((name, folder, card))
    return out


def resolve_model(value: str | Path | None, log: Callable[[str], Any] | None = None) -> Path:
    """A ``--model`` value -> a run folder. None: the default shipped model; a shipped name (exactly,
    e.g. ``general``; write ``./general`` for a folder of that name): that model, verified; else the path."""
    if value is None or str(value) in SHIPPED:
        name = DEFAULT_MODEL if value is None else str(value)
        verify_shipped(name)
        if log is not None and value is None:
            log(f"no --model given: using the shipped '{name}' model (graspnerf models list)")
        return shipped_dir(name)
    return Path(value)
