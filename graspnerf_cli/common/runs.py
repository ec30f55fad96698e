"""Run folders shared by pretrain, transfer and evaluate.

A run folder holds ``manifest.json`` (written last: its presence means the run is complete),
``weights.safetensors``, ``metrics.jsonl`` and ``checkpoints/ckpt-<step>.pt``. Checkpoints hold only
tensors, numbers, strings and containers, so they load with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from pydantic import BaseModel
from pydantic import ValidationError as PydanticValidationError

from .atomic import atomic_path, ensure_writable_dir, write_text_atomic
from .errors import UsageError, ValidationError

MANIFEST = "manifest.json"
RUNS_ENV = "GRASPNERF_RUNS"


def runs_root() -> Path:
    """Where runs go by default: $GRASPNERF_RUNS, else ./runs (as $GRASPNERF_DATASETS sets the store)."""
    import os

    return Path(os.environ.get(RUNS_ENV) or "runs")


WEIGHTS = "weights.safetensors"
METRICS = "metrics.jsonl"
CHECKPOINTS = "checkpoints"


class RunDir:
    """One run's folder. Nothing in it is visible half-written."""

    def __init__(self, path: Path):
        self.path = Path(path)

    @property
    def manifest_path(self) -> Path:
        return self.path / MANIFEST

    @property
    def weights_path(self) -> Path:
        return self.path / WEIGHTS

    @property
    def metrics_path(self) -> Path:
        return self.path / METRICS

    @property
    def checkpoint_dir(self) -> Path:
        return self.path / CHECKPOINTS

    def is_complete(self) -> bool:
        return self.manifest_path.is_file()

    def read_manifest_json(self) -> dict[str, Any]:
        try:
            return json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise UsageError(
                f"{self.path} is not a finished run (no {MANIFEST})", hint="pass the folder a run wrote"
            ) from exc
        except json.JSONDecodeError as exc:
            raise ValidationError(f"{self.manifest_path} is not valid JSON: {exc.msg} at line {exc.lineno}") from exc

    def load_manifest(self, model: type[BaseModel]) -> BaseModel:
        data = self.read_manifest_json()
        try:
            return model.model_validate(data)
        except PydanticValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "(root)"
            raise ValidationError(
                f"{self.manifest_path}: field '{where}': {first['msg']}",
                hint=f"expected a {model.__name__}",
            ) from exc

    def prepare(self, fingerprint: str, *, force: bool, resume: bool) -> str:
        """Decide what to do with the folder: 'skip' (identical finished run), 'resume' or 'fresh'.

        A finished run with the same fingerprint is reused unless ``force``; one with another
        fingerprint is never overwritten silently.
        """
        ensure_writable_dir(self.path.parent)
        if self.is_complete() and not force:
            existing = self.read_manifest_json().get("fingerprint")
            if existing == fingerprint:
                return "skip"
            raise UsageError(
                f"{self.path} already holds a finished run with a different config or inputs",
                hint="choose another --out, or pass --force to replace it",
            )
        if force and self.path.exists():
            shutil.rmtree(self.path)
        if resume and self.latest_checkpoint_path() is not None:
            return "resume"
        if not force and not resume and self.latest_checkpoint_path() is not None:
            raise UsageError(
                f"{self.path} holds an unfinished run",
                hint="pass --resume to continue it, or --force to start over",
            )
        if self.path.exists() and not resume:
            shutil.rmtree(self.path)
        self.path.mkdir(parents=True, exist_ok=True)
        return "fresh"

    # -- checkpoints ---------------------------------------------------------------------------
    def checkpoint_paths(self) -> list[Path]:
        if not self.checkpoint_dir.is_dir():
            return []
        return sorted(self.checkpoint_dir.glob("ckpt-*.pt"), key=lambda p: int(p.stem.split("-")[1]))

    def latest_checkpoint_path(self) -> Path | None:
        paths = self.checkpoint_paths()
        return paths[-1] if paths else None

    def save_checkpoint(self, step: int, state: dict[str, Any], keep: int = 2) -> Path:
        import torch

        path = self.checkpoint_dir / f"ckpt-{step:08d}.pt"
        with atomic_path(path) as tmp:
            torch.save(state, tmp)
        for old in self.checkpoint_paths()[:-keep]:
            old.unlink(missing_ok=True)
        return path

    def load_checkpoint(self, path: Path | None = None) -> dict[str, Any]:
        import pickle

        import torch

        path = path or self.latest_checkpoint_path()
        if path is None:
            raise UsageError(f"{self.path} has no checkpoint to resume from", hint="start without --resume")
        try:
            return torch.load(path, map_location="cpu", weights_only=True)
        except (RuntimeError, EOFError, pickle.UnpicklingError, OSError, ValueError) as exc:
            raise ValidationError(
                f"checkpoint {path} is corrupt or not a weights-only checkpoint: {str(exc).splitlines()[0]}",
                hint="delete it to fall back to the previous one, or start over with --force",
            ) from exc

    # -- metrics and outputs -------------------------------------------------------------------
    def log_metrics(self, record: dict[str, Any]) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.metrics_path, "a", encoding="utf-8") as f:
            f.write(json.dumps(record, default=float) + "\n")

    def truncate_metrics(self, after_step: int) -> None:
        """Drop metric lines logged after ``after_step`` (they are redone on resume)."""
        if not self.metrics_path.exists():
            return
        kept = [
            line
            for line in self.metrics_path.read_text(encoding="utf-8").splitlines()
            if line.strip() and json.loads(line).get("step", 0) <= after_step
        ]
        write_text_atomic(self.metrics_path, "".join(line + "\n" for line in kept))

    def read_metrics(self) -> list[dict[str, Any]]:
        if not self.metrics_path.exists():
            return []
        return [json.loads(line) for line in self.metrics_path.read_text(encoding="utf-8").splitlines() if line]

    def write_weights(self, state_dict: dict[str, Any], metadata: dict[str, str] | None = None) -> None:
        from safetensors.torch import save_file

        tensors = {k: v.detach().contiguous().cpu() for k, v in state_dict.items()}
        with atomic_path(self.weights_path) as tmp:
            save_file(tensors, str(tmp), metadata=metadata)

    def load_weights(self) -> dict[str, Any]:
        return load_safetensors(self.weights_path)

    def write_manifest(self, manifest: BaseModel) -> None:
        write_text_atomic(self.manifest_path, manifest.model_dump_json(indent=2) + "\n")


def load_safetensors(path: Path) -> dict[str, Any]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        return load_file(str(path))
    except FileNotFoundError as exc:
        raise UsageError(f"weights file {path} does not exist") from exc
    except (SafetensorError, OSError) as exc:
        raise ValidationError(f"weights file {path} is corrupt: {exc}") from exc
