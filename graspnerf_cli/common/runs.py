"""Run folders shared by pretrain, transfer and evaluate.

A run folder holds ``manifest.json`` (written last: its presence means the run is complete),
``weights.safetensors``, ``metrics.jsonl`` and ``checkpoints/ckpt-<step>.pt``, plus ``.graspnerf-run.json``
(the run marker: which stage's run this is) and ``.lock`` (held while a stage writes the folder). A stage
deletes only a folder that carries its own kind's marker or manifest (see ``RunDir.prepare``). Checkpoints hold only
tensors, numbers, strings and containers, so they load with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pydantic import BaseModel
from pydantic import ValidationError as PydanticValidationError

from .atomic import (
    atomic_path,
    ensure_writable_dir,
    write_bytes_atomic,
    write_json_atomic,
    write_text_atomic,
)
from .errors import (
    CheckpointError,
    StorageError,
    UsageError,
    ValidationError,
    one_line,
    storage_failure,
)
from .locks import LOCK_NAME, FolderLock
from .run_kinds import stage_of
from .run_manifest import RunManifest
from .versions import check_version
from .weights import HASH_SUFFIX, check_hash, hash_path, load_safetensors, safetensors_bytes, write_hash

MANIFEST = "manifest.json"
RUNS_ENV = "GRASPNERF_RUNS"


def runs_root() -> Path:
    """Where runs go by default: $GRASPNERF_RUNS, else ./runs (as $GRASPNERF_DATASETS sets the store)."""
    import os

    return Path(os.environ.get(RUNS_ENV) or "runs")


RUN_MARKER = ".graspnerf-run.json"  # written when a stage starts a fresh run: {"kind": ..., "fingerprint": ...}
# The temporary that atomic_path writes the marker to (tempfile.mkstemp's prefix and suffix): a kill between
# writing and renaming it leaves one behind, in a folder that held nothing else (it was just cleared).
_MARKER_TMP = re.compile(r"\." + re.escape(RUN_MARKER) + r"\.[A-Za-z0-9_]+\.tmp")
WEIGHTS = "weights.safetensors"
METRICS = "metrics.jsonl"
CHECKPOINTS = "checkpoints"
# The finished items of a stage that continues where it stopped (evaluate: one line per scene; common/journal.py).
JOURNAL = "results.partial.jsonl"


class _InRun:
    """A `RunDir` attribute that is the path of one entry of the run folder (``run.path / name``)."""

    def __init__(self, name: str):
        self.name = name

    def __get__(self, run: Any, owner: type | None = None) -> Any:
        return self if run is None else run.path / self.name


class RunDir:
    """One run's folder. Nothing in it is visible half-written."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._lock: FolderLock | None = None

    manifest_path = _InRun(MANIFEST)
    weights_path = _InRun(WEIGHTS)
    metrics_path = _InRun(METRICS)
    checkpoint_dir = _InRun(CHECKPOINTS)
    journal_path = _InRun(JOURNAL)

    def is_complete(self) -> bool:
        return self.manifest_path.is_file()

    def read_manifest_json(self) -> dict[str, Any]:
        """The manifest as a JSON object; a missing one is a UsageError, anything unreadable a ValidationError."""
        try:
            data = json.loads(self.manifest_path.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise UsageError(
                f"{self.path} is not a finished run (no {MANIFEST})", hint="pass the folder a run wrote"
            ) from exc
        except json.JSONDecodeError as exc:
            raise ValidationError(f"{self.manifest_path} is not valid JSON: {exc.msg} at line {exc.lineno}") from exc
        except UnicodeDecodeError as exc:
            raise ValidationError(f"{self.manifest_path} is not UTF-8 text (byte {exc.start})") from exc
        except OSError as exc:  # a folder named manifest.json, an unreadable file
            raise ValidationError(f"cannot read {self.manifest_path}: {exc.strerror}") from exc
        if not isinstance(data, dict):
            raise ValidationError(
                f"{self.manifest_path} holds a JSON {type(data).__name__}, not an object",
                hint="pass the folder a run wrote",
            )
        return data

    def load_manifest(self, model: type[BaseModel]) -> BaseModel:
        """The manifest as ``model``; a `RunManifest` of another schema version is refused first."""
        data = self.read_manifest_json()
        if isinstance(model, type) and issubclass(model, RunManifest):
            self._check_schema_version(data, model)
        try:
            return model.model_validate(data)
        except PydanticValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "(root)"
            raise ValidationError(
                f"{self.manifest_path}: field '{where}': {first['msg']}",
                hint=f"expected a {model.__name__}",
            ) from exc

    def check_kind(self, expected: str, flag: str) -> dict[str, Any]:
        """The manifest JSON, after checking its ``kind`` is ``expected`` (``flag`` names the option to fix)."""
        data = self.read_manifest_json()
        kind = data.get("kind")
        if kind != expected:
            raise ValidationError(
                f"{self.manifest_path} is a '{kind}' manifest, not a '{expected}' one",
                hint=f"pass a {expected} run folder to {flag}",
            )
        return data

    def _check_schema_version(self, data: dict[str, Any], model: type[RunManifest]) -> None:
        kind = data.get("kind") or model.expected_kind()
        check_version(
            data.get("schema_version"),
            model.expected_schema_version(),
            what=f"{self.manifest_path}: {kind} manifest",
            rerun=f"re-run `graspnerf {stage_of(kind)} --force` into it (or into a new --out)",
        )

    def prepare(self, fingerprint: str, *, kind: str, force: bool, resume: bool) -> str:
        """Lock the folder and decide what to do with it: 'skip' (identical finished run), 'resume' or 'fresh'.

        Only a folder that is a run of ``kind`` (its manifest, its run marker, or the checkpoints of an
        unfinished run) is ever cleared; a missing or empty folder is used as is; anything else is a
        UsageError naming it. A finished run with the same fingerprint is reused unless ``force``; one
        with another fingerprint is never overwritten silently. An unfinished run with a checkpoint is
        'resume' only with ``resume`` (training stages: ``--resume``); one whose journal (``JOURNAL``,
        common/journal.py) holds finished items is 'resume' when its fingerprint is this one, on a plain
        re-run, and a UsageError otherwise (``force`` starts over). The lock is held until ``release()``
        (or the process ends): a second stage on the same folder fails at once with exit 2.
        """
        self._check_ours(kind)  # before creating anything: a refused folder is left untouched
        ensure_writable_dir(self.path)
        self._lock = FolderLock(self.path, f"run folder (--out) of {stage_of(kind)}")
        self._lock.acquire()
        try:
            return self._decide(fingerprint, kind, force=force, resume=resume)
        except BaseException:
            self.release()
            raise

    def release(self) -> None:
        """Drop the folder lock taken by ``prepare`` (closing the process does too)."""
        lock = getattr(self, "_lock", None)
        if lock is not None:
            lock.release()
            self._lock = None

    def _decide(self, fingerprint: str, kind: str, *, force: bool, resume: bool) -> str:
        self._check_ours(kind)  # again under the lock
        if self.is_complete():
            if not force:
                existing = self.read_manifest_json().get("fingerprint")
                if existing == fingerprint:
                    return "skip"
                raise UsageError(
                    f"{self.path} already holds a finished run with a different config or inputs",
                    hint="choose another --out, or pass --force to replace it",
                )
        elif self.latest_checkpoint_path() is not None and not force:
            if resume:
                return "resume"
            raise UsageError(
                f"{self.path} holds an unfinished run",
                hint="pass --resume to continue it, or --force to start over",
            )
        elif not force and (kept := self._journal_entries(kind)) is not None:
            found, n = kept
            if found == fingerprint:
                return "resume"  # a stage with a journal continues on a plain re-run (its items are independent)
            raise UsageError(
                f"{self.path} holds an unfinished {stage_of(kind)} run of another config or inputs "
                f"({n} finished item(s) in {JOURNAL})",
                hint="re-run with the options that started it to continue it, choose another --out, "
                "or pass --force to start over",
            )
        self._clear()
        write_json_atomic(self.path / RUN_MARKER, {"kind": kind, "fingerprint": fingerprint})
        return "fresh"

    def _journal_entries(self, kind: str) -> tuple[str | None, int] | None:
        """(fingerprint, entries) of the folder's journal when it holds at least one finished item, else None."""
        from .journal import read_journal

        state = read_journal(self.journal_path, kind)
        if state is None or not state.entries:
            return None
        return state.fingerprint, len(state.entries)

    def _clear(self) -> None:
        """Empty the folder (a run of this stage's kind, checked by _check_ours), keeping the lock file."""
        for child in self.path.iterdir():
            if child.name == LOCK_NAME:
                continue
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()

    def _check_ours(self, kind: str) -> None:
        """UsageError unless the folder is missing, empty, or a run of ``kind``."""
        stage = stage_of(kind)
        if not self.path.exists():
            if self.path.is_symlink():
                raise UsageError(f"--out {self.path} is a dangling symbolic link", hint="choose another --out")
            return
        if not self.path.is_dir():
            raise UsageError(f"--out {self.path} is a file, not a run folder", hint="choose a folder for --out")
        names = {c.name for c in self.path.iterdir()} - {LOCK_NAME}
        if not {n for n in names if not self._is_marker_tmp(n)}:
            return  # empty, or only a marker temporary left by a kill just after the folder was cleared
        if MANIFEST in names:
            try:
                found = json.loads(self.manifest_path.read_text(encoding="utf-8")).get("kind")
            except (OSError, UnicodeDecodeError, ValueError, AttributeError):
                found = None
            if found != kind:
                what = f"a '{found}' manifest" if isinstance(found, str) else "a manifest.json that is not a run's"
                raise UsageError(
                    f"--out {self.path} holds {what}, not a {stage} run; refusing to overwrite it",
                    hint="choose a new or empty folder for --out",
                )
            return
        marker = self._marker_kind()
        if marker == kind:
            return
        if marker is None and self._legacy_unfinished(names):
            return
        what = f"a {stage_of(marker)} run" if marker else f"{len(names)} entries that are not a {stage} run"
        raise UsageError(
            f"--out {self.path} is not empty: it holds {what}; refusing to delete or overwrite it",
            hint="choose a new or empty folder for --out",
        )

    def _marker_kind(self) -> str | None:
        try:
            data = json.loads((self.path / RUN_MARKER).read_text(encoding="utf-8"))
            kind = data.get("kind") if isinstance(data, dict) else None
            return kind if isinstance(kind, str) else None
        except (OSError, UnicodeDecodeError, ValueError):
            return None

    def _is_marker_tmp(self, name: str) -> bool:
        """A leftover temporary of the run marker: its name, and a small regular file (not a link or folder)."""
        if not _MARKER_TMP.fullmatch(name):
            return False
        child = self.path / name
        return child.is_file() and not child.is_symlink() and child.stat().st_size <= 4096

    def _legacy_unfinished(self, names: set[str]) -> bool:
        """An unfinished run written before run markers existed: only run files, and a latest checkpoint
        that graspnerf wrote (a weights-only dict recording a fingerprint), never recognised by names alone."""
        known = {WEIGHTS, WEIGHTS + HASH_SUFFIX, METRICS, CHECKPOINTS, "results.jsonl"}
        if not all(n in known or (n.startswith(".") and n.endswith(".tmp")) for n in names):
            return False
        path = self.latest_checkpoint_path()
        if path is None or path.is_symlink() or not path.is_file():
            return False
        try:
            ckpt = self.load_checkpoint(path)
        except ValidationError:
            return False
        return isinstance(ckpt, dict) and isinstance(ckpt.get("fingerprint"), str)

    # -- checkpoints ---------------------------------------------------------------------------
    def checkpoint_paths(self) -> list[Path]:
        if not self.checkpoint_dir.is_dir():
            return []
        found = [p for p in self.checkpoint_dir.glob("ckpt-*.pt") if re.fullmatch(r"ckpt-\d+\.pt", p.name)]
        return sorted(found, key=lambda p: int(p.stem.split("-")[1]))

    def latest_checkpoint_path(self) -> Path | None:
        paths = self.checkpoint_paths()
        return paths[-1] if paths else None

    def save_checkpoint(self, step: int, state: dict[str, Any], keep: int = 2) -> Path:
        import torch

        path = self.checkpoint_dir / f"ckpt-{step:08d}.pt"
        with atomic_path(path) as tmp:
            try:
                torch.save(state, tmp)
            except (OSError, RuntimeError) as exc:  # torch's writer reports a full disk without errno
                raise StorageError(
                    f"cannot write checkpoint {path}: {one_line(exc)[:160]}",
                    hint="free disk space or choose another --out; the previous checkpoint is kept",
                ) from exc
        write_hash(path)
        for stale in self.checkpoint_dir.glob(".ckpt-*.tmp"):  # a killed writer's; the folder lock is ours
            stale.unlink(missing_ok=True)
        for old in self.checkpoint_paths()[:-keep]:
            old.unlink(missing_ok=True)
            hash_path(old).unlink(missing_ok=True)
        return path

    def load_checkpoint(self, path: Path | None = None) -> dict[str, Any]:
        import pickle

        import torch

        path = path or self.latest_checkpoint_path()
        if path is None:
            raise UsageError(f"{self.path} has no checkpoint to resume from", hint="start without --resume")
        check_hash(path, hint="delete it to fall back to the previous one, or start over with --force")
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
        try:
            with open(self.metrics_path, "a", encoding="utf-8") as f:
                f.write(json.dumps(record, default=float) + "\n")
        except OSError as exc:
            full = storage_failure(exc, self.metrics_path)
            if full is not None:
                raise full from exc
            raise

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
        tensors = {k: v.detach().contiguous().cpu() for k, v in state_dict.items()}
        write_bytes_atomic(self.weights_path, safetensors_bytes(tensors, metadata))
        write_hash(self.weights_path)

    def load_weights(self) -> dict[str, Any]:
        check_hash(self.weights_path, hint="the file was changed or damaged; re-run the stage with --force")
        return load_safetensors(self.weights_path)

    def write_manifest(self, manifest: BaseModel) -> None:
        write_text_atomic(self.manifest_path, manifest.model_dump_json(indent=2) + "\n")


def resume_checkpoint(
    run: RunDir,
    fingerprint: str,
    restore: Callable[[dict[str, Any]], int],
    total_steps: int,
    *,
    kind: str | None = None,
    truncate_metrics: bool = True,
) -> tuple[int, dict[str, Any]]:
    """Continue ``run`` from its latest checkpoint (what every training stage's ``--resume`` does).

    The checkpoint must be this run's (its ``fingerprint``, and its ``kind`` when given); ``restore``
    loads its state into the stage's model and optimiser and returns its step, which must lie in
    0..``total_steps``. metrics.jsonl is cut back to that step. Returns (step, checkpoint). Anything
    that does not fit is one `CheckpointError` (exit 2) naming the file.
    """
    path = run.latest_checkpoint_path()
    ckpt = run.load_checkpoint()
    if ckpt.get("fingerprint") != fingerprint or (kind is not None and ckpt.get("kind") != kind):
        raise CheckpointError(
            f"checkpoint {path} belongs to another config or other inputs",
            hint="resume with the same options, or pass --force to start over",
        )
    try:
        step = int(restore(ckpt))
        if not 0 <= step <= total_steps:
            raise ValueError(f"step {step} is outside 0..{total_steps}")
    except (KeyError, RuntimeError, ValueError, TypeError) as exc:
        what = f"field {exc} is missing" if isinstance(exc, KeyError) else one_line(exc)
        raise CheckpointError(
            f"checkpoint {path} does not fit this run: {what}",
            hint="delete it to fall back to the previous one, or start over with --force",
        ) from exc
    if truncate_metrics:
        run.truncate_metrics(step)
    return step, ckpt


def recorded_path(value: str | Path, manifest_dir: Path) -> Path:
    """A path recorded in a manifest, as every reader resolves it: absolute as written, or relative to
    the folder of the manifest that records it (never to the working directory). Writers record absolute
    paths."""
    p = Path(value)
    return p if p.is_absolute() else (Path(manifest_dir).absolute() / p).resolve()


def run_path(base: Path, name: str) -> Path:
    """``base / name`` for a default run folder: ``name`` must be one plain folder name (no separator,
    not '.' or '..'), so a default output never lands outside ``base``."""
    if name in ("", ".", "..") or "/" in name or "\\" in name or "\0" in name or len(name) > 255:
        raise UsageError(f"cannot build an output folder name from {name[:80]!r}", hint="pass --out explicitly")
    return Path(base) / name
