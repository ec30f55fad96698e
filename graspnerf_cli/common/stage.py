"""The skeleton every stage runs, and the one result type it returns.

    fp = <the stage's fingerprint of its inputs and config>
    return run_stage(out, fp, kind=..., manifest=ItsManifest, done=..., describe=..., body=..., force=...)

`run_stage` locks and prepares the run folder (`RunDir.prepare`: skip | resume | fresh), and
    skip:           StageResult("skipped", run, the finished run's manifest)   # body never runs
    fresh / resume: body(StageRun) -> manifest; StageResult(done, or "resumed")
and releases the folder lock however the stage ends. The body is the stage's own work: its loop, its
outputs, and `StageRun.finish(manifest, weights=...)` (weights, then the manifest: written last).
A training stage's body runs in the loop of common/trainer.py, which resumes with
`StageRun.resume_from(restore, total)` (common/runs.py: resume_checkpoint).

Under DDP only the ``main`` process prepares the folder; ``share`` (a broadcast from it) gives every
other process the same decision. Run kinds: backbone (pretrain), grasp_model (transfer), eval
(evaluate), declutter, pick_model (train-baseline).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from .errors import UsageError, ValidationError
from .runs import RunDir, resume_checkpoint

SKIPPED = "skipped"
RESUMED = "resumed"


@dataclass
class StageResult:
    """What every stage returns.

    ``status``: "skipped" (an identical finished run was reused), "trained" or "resumed" (a training
    stage), "evaluated" or "resumed" (evaluate; "resumed" when it continued from the scenes its journal
    kept), "done" (declutter). ``manifest`` is the run's manifest (the one
    written, or for a skip the one found). ``doc`` is what the stage's ``--json`` prints.
    ``main_process`` is False on DDP ranks > 0, which print nothing.
    """

    status: str
    run: Path
    manifest: Any
    doc: dict[str, Any] = field(default_factory=dict)
    main_process: bool = True

    @property
    def skipped(self) -> bool:
        return self.status == SKIPPED


@dataclass
class StageRun:
    """An open, locked run folder and what `RunDir.prepare` decided: "resume" or "fresh"."""

    run: RunDir
    action: str
    fingerprint: str
    main: bool = True
    setup: Any = None  # what `run_stage`'s ``setup`` built for this run (None without one)

    @property
    def resume(self) -> bool:
        return self.action == "resume"

    def resume_from(self, restore: Callable[[dict[str, Any]], int], total_steps: int, **kw: Any) -> tuple[int, Any]:
        """(step, checkpoint) to continue from: (0, None) for a fresh run, else `resume_checkpoint`'s.
        Only the main process cuts metrics.jsonl back."""
        if not self.resume:
            return 0, None
        kw.setdefault("truncate_metrics", self.main)
        return resume_checkpoint(self.run, self.fingerprint, restore, total_steps, **kw)

    def finish(
        self,
        manifest: BaseModel,
        weights: dict[str, Any] | None = None,
        metadata: dict[str, str] | None = None,
    ) -> BaseModel:
        """Write the weights (if any), then the manifest (last: it marks the run complete). Main process only."""
        if self.main:
            if weights is not None:
                self.run.write_weights(weights, metadata=metadata)
            self.run.write_manifest(manifest)
        return manifest


def manifest_doc(status: str, run: Path, manifest: BaseModel) -> dict[str, Any]:
    """The ``--json`` document of a stage that prints its manifest (evaluate, declutter): the status, the
    run folder, then the manifest."""
    return {"status": status, "run": str(run), **manifest.model_dump(mode="json")}


def holds_finished_run(out: Path, fingerprint: str) -> bool:
    """Whether ``out`` holds the finished run of ``fingerprint``, read without the lock: `run_stage` then
    leaves the stage's setup out, since it will skip (it decides again under the lock)."""
    run = RunDir(Path(out))
    if not run.is_complete():
        return False
    try:
        return run.read_manifest_json().get("fingerprint") == fingerprint
    except (UsageError, ValidationError):
        return False  # run_stage reports it


def run_stage(
    out: Path,
    fingerprint: str,
    *,
    kind: str,
    manifest: type[BaseModel],
    done: str,
    body: Callable[[StageRun], BaseModel],
    describe: Callable[[str, Path, Any], dict[str, Any]],
    force: bool,
    resume: bool = False,
    main: bool = True,
    share: Callable[[Any], Any] | None = None,
    on_skip: Callable[[Path], None] | None = None,
    setup: Callable[[], Any] | None = None,
) -> StageResult:
    """Run one stage into run folder ``out`` (see the module doc): lock, skip | resume | fresh, release.

    ``body`` does the work of a fresh or resumed run and returns its manifest; ``describe(status, run,
    manifest)`` is the ``--json`` document; ``on_skip(run)`` (optional) says that a run was reused.
    ``setup()`` (optional) builds what the work needs (the model, the data, the simulator) and refuses what
    does not fit. It runs before the folder is touched, so a refusal leaves nothing behind, unless the folder
    holds this finished run: a skip never pays for it. The body finds it as ``sr.setup``; a setup that is a
    context manager is closed when the stage ends.
    """
    with ExitStack() as stack:
        built = setup is not None and (force or not holds_finished_run(out, fingerprint))
        ready = _entered(stack, setup()) if built else None
        run = RunDir(Path(out))
        stack.callback(run.release)
        action = run.prepare(fingerprint, kind=kind, force=force, resume=resume) if main else None
        if share is not None:
            action = share(action)
        if action == "skip":
            if on_skip is not None:
                on_skip(run.path)
            found = run.load_manifest(manifest)
            return StageResult(SKIPPED, run.path, found, describe(SKIPPED, run.path, found), main)
        if setup is not None and not built:  # the folder changed since it was read
            ready = _entered(stack, setup())
        result = body(StageRun(run, str(action), fingerprint, main, ready))
        status = RESUMED if action == "resume" else done
        return StageResult(status, run.path, result, describe(status, run.path, result), main)


def _entered(stack: ExitStack, ready: Any) -> Any:
    return stack.enter_context(ready) if isinstance(ready, AbstractContextManager) else ready
