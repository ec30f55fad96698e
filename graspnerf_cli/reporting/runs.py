"""Find and read eval runs for the report: folders holding an EvalManifest (or folders of them)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..common.errors import DataCorruptionError, UsageError
from ..common.runs import MANIFEST, RunDir
from ..grasping.evaluation.eval_manifest import RESULTS_FILE, EvalManifest, SceneResult


@dataclass(frozen=True)
class EvalRun:
    path: Path
    manifest: EvalManifest

    @property
    def column(self) -> tuple[str, str]:
        return self.manifest.model.head, self.manifest.model.backbone


def _is_eval(path: Path) -> bool:
    run = RunDir(path)
    return run.is_complete() and run.read_manifest_json().get("kind") == "eval"


def load_eval_runs(paths: list[Path]) -> list[EvalRun]:
    """Each path is an eval run folder, or a folder whose sub-folders (any depth) hold eval runs."""
    runs: list[EvalRun] = []
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise UsageError(f"{p} does not exist", hint="pass eval run folders written by `graspnerf evaluate`")
        if (p / MANIFEST).is_file():
            found = [p]
        else:
            found = sorted(m.parent for m in p.rglob(MANIFEST) if _is_eval(m.parent))
            if not found:
                raise UsageError(
                    f"{p} holds no eval runs", hint="pass eval run folders written by `graspnerf evaluate`"
                )
        for f in found:
            runs.append(EvalRun(f, RunDir(f).load_manifest(EvalManifest)))  # type: ignore[arg-type]
    if not runs:
        raise UsageError("no eval runs given", hint="pass eval run folders written by `graspnerf evaluate`")
    return runs


def read_eval_results(run_dir: Path) -> list[SceneResult]:
    """An eval run's results.jsonl; a line that is not a scene result is DataCorruptionError (exit 3)."""
    from pydantic import ValidationError as PydanticValidationError

    from ..grasping.evaluation.eval_results import read_results

    path = Path(run_dir) / RESULTS_FILE
    try:
        return read_results(run_dir)
    except PydanticValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "(line)"
        raise DataCorruptionError(
            f"{path} holds a line that is not a scene result: {where}: {first['msg']}",
            hint="re-run `graspnerf evaluate --force` into that run folder",
        ) from exc
    except UnicodeDecodeError as exc:
        raise DataCorruptionError(
            f"{path} is not UTF-8 text (byte {exc.start})", hint="re-run `graspnerf evaluate --force`"
        ) from exc
    except OSError as exc:
        raise DataCorruptionError(
            f"cannot read {path}: {exc.strerror}", hint="re-run `graspnerf evaluate --force`"
        ) from exc
