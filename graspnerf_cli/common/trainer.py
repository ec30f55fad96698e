"""The one training loop, and the protocol a training stage's body follows to run in it.

    return run_training(out, fp, req, kind=..., manifest=..., describe=..., body=lambda sr: ItsBody(sr, ...))

A body (`TrainerBody`: pretrain, transfer, train-baseline) holds a run's model, optimiser and data
and says what one step does; `train` owns what every training stage does the same way: resume from the
latest checkpoint, the progress bar, the non-finite-loss check, writing metrics lines, the checkpoint
cadence (every ``checkpoint_every`` steps and the last one) and, last, weights then the manifest.

Per step ``s`` (0-based; ``done = s + 1``):

    loss = body.train_step(s, check)              # check(loss, where) ends the run on a non-finite loss
    evaluation = body.evaluate(done)              # every eval_every steps and the last one (0: never)
    line, fields = body.metrics(done, loss)       # every log_every steps and the last one
    metrics.jsonl += line (+ evaluation, its own line or joined to the step's); progress.update(fields)
    checkpoint {kind?, step, **body.state(), fingerprint} every checkpoint_every steps and the last one

Only the main process (``StageRun.main``) writes metrics lines and checkpoints.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from pydantic import BaseModel

from .errors import TrainingDivergedError
from .progress import TrainingProgress
from .runs import RunDir
from .stage import StageResult, StageRun, run_stage

Check = Callable[[Any, str], None]  # check(loss, where): raises TrainingDivergedError on a non-finite loss


@dataclass(frozen=True)
class LoopSpec:
    """The shape of a run's loop: its length and cadences, and how it names itself."""

    description: str  # the progress bar's
    label: str  # the divergence message's: "<label> loss became nan at <where>"
    total_steps: int
    checkpoint_every: int
    log_every: int = 1
    eval_every: int = 0  # 0: evaluate() is never called
    eval_joins_line: bool = False  # an evaluation's metrics join the step's line (else a line of their own)
    kind: str | None = None  # checked on resume and written first in each checkpoint
    plain: bool | None = None  # TrainingProgress(plain=)


@dataclass
class Evaluation:
    """A periodic evaluation's metrics (a metrics line, or part of one) and a line for the log."""

    metrics: dict[str, Any] = field(default_factory=dict)
    message: str | None = None


@dataclass
class Finished:
    """What a run leaves: its manifest, and the weights (with their metadata) written before it."""

    manifest: BaseModel
    weights: dict[str, Any] | None
    metadata: dict[str, str] | None = None


class TrainerBody(Protocol):
    """One training stage's state and steps (see the module doc for the order of the calls)."""

    spec: LoopSpec

    def state(self) -> dict[str, Any]:
        """What a checkpoint holds beside its kind, step and fingerprint (model, optimiser, ...)."""
        ...

    def restore(self, state: dict[str, Any]) -> None:
        """Load a checkpoint's state (`state`'s keys) into the model and optimiser."""
        ...

    def begin(self, start: int, checkpoint: dict[str, Any] | None) -> list[str]:
        """Work before the first step (from ``start``, resumed from ``checkpoint`` or None); its log lines."""
        ...

    def train_step(self, step: int, check: Check) -> float:
        """One optimiser step; ``check(loss, where)`` before the update; returns the step's loss."""
        ...

    def metrics(self, done: int, loss: float) -> tuple[dict[str, Any] | None, dict[str, Any]]:
        """(the metrics line after step ``done``, None for none; the progress bar's fields)."""
        ...

    def evaluate(self, done: int) -> Evaluation | None:
        """The periodic evaluation after step ``done`` (None: nothing to report)."""
        ...

    def divergence_hint(self, last_checkpoint: Path | None) -> str:
        """The hint of the error a non-finite loss raises."""
        ...

    def finish(self, steps: int, loss: float) -> Finished:
        """The manifest and weights after ``steps`` steps; ``loss`` is the last step's (or the last logged)."""
        ...


def due(done: int, every: int, total: int) -> bool:
    """Whether a cadence of ``every`` steps falls on step ``done``: its multiples and the last step."""
    return done % every == 0 or done == total


def last_logged_loss(run: RunDir) -> float:
    """The loss of the last metrics line that has one (NaN if none): a run resumed at its end takes no step."""
    return next((float(r["loss"]) for r in reversed(run.read_metrics()) if "loss" in r), float("nan"))


def train(body: TrainerBody, sr: StageRun) -> BaseModel:
    """Run ``body`` in the open run folder ``sr`` (fresh or resumed) and write its weights and manifest."""
    spec, run = body.spec, sr.run

    def restore(ckpt: dict[str, Any]) -> int:
        body.restore(ckpt)
        return int(ckpt["step"])

    start, ckpt = sr.resume_from(restore, spec.total_steps, **({"kind": spec.kind} if spec.kind else {}))
    opening = body.begin(start, ckpt)
    check = finite_check(spec.label, lambda: body.divergence_hint(run.latest_checkpoint_path()))
    loss = float("nan")
    with TrainingProgress(spec.total_steps, spec.description, plain=spec.plain) as progress:
        for line in opening:
            progress.log(line)
        for step in range(start, spec.total_steps):
            loss = body.train_step(step, check)
            _after_step(body, sr, step + 1, loss, progress)
    if not math.isfinite(loss):
        loss = last_logged_loss(run)
    out = body.finish(max(start, spec.total_steps), loss)
    return sr.finish(out.manifest, out.weights, metadata=out.metadata)


def finite_check(label: str, hint: Callable[[], str]) -> Check:
    """The check a step makes of its loss before the update: a non-finite one raises TrainingDivergedError
    ("<label> loss became nan at <where>", with ``hint()``)."""

    def check(loss: Any, where: str) -> None:
        value = loss.item() if hasattr(loss, "item") else float(loss)  # a tensor, without autograd's warning
        if not math.isfinite(value):
            raise TrainingDivergedError(f"{label} loss became {value} at {where}", hint=hint())

    return check


def _after_step(body: TrainerBody, sr: StageRun, done: int, loss: float, progress: TrainingProgress) -> None:
    """The evaluation, metrics line, progress and checkpoint that fall on step ``done``."""
    spec, run = body.spec, sr.run
    evaluation = body.evaluate(done) if spec.eval_every and due(done, spec.eval_every, spec.total_steps) else None
    if due(done, spec.log_every, spec.total_steps):
        line, fields = body.metrics(done, loss)
        if line is not None and evaluation is not None and spec.eval_joins_line:
            line.update(evaluation.metrics)
        if line is not None and sr.main:
            run.log_metrics(line)
        progress.update(done, **fields)
    if evaluation is not None and not spec.eval_joins_line:
        if evaluation.metrics and sr.main:
            run.log_metrics({"step": done, **evaluation.metrics})
        if evaluation.message is not None:
            progress.log(evaluation.message)
    if sr.main and due(done, spec.checkpoint_every, spec.total_steps):
        head = {"kind": spec.kind} if spec.kind else {}
        run.save_checkpoint(done, {**head, "step": done, **body.state(), "fingerprint": sr.fingerprint})


def run_training(
    out: Path, fingerprint: str, req: Any, *, body: Callable[[StageRun], TrainerBody], **stage: Any
) -> StageResult:
    """`run_stage` for a training stage: done = "trained", ``req.force`` / ``req.resume``, and a body
    run by `train`. ``stage``: run_stage's kind, manifest, describe (and main, share under DDP)."""
    return run_stage(
        out,
        fingerprint,
        done="trained",
        body=lambda sr: train(body(sr), sr),
        force=req.force,
        resume=req.resume,
        **stage,
    )
