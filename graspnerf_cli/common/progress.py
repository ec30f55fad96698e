"""Progress for long work: a rich bar on a terminal, plain log lines otherwise (pipes, CI, --json)."""

from __future__ import annotations

import sys
import time
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


def _fmt(metrics: dict[str, Any]) -> str:
    parts = []
    for key, value in metrics.items():
        parts.append(f"{key}={value:.4g}" if isinstance(value, float) else f"{key}={value}")
    return " ".join(parts)


class TrainingProgress:
    """``with TrainingProgress(total, "pretrain") as p: p.update(step, loss=..., psnr=...)``.

    Plain mode prints one line at most every ``every_s`` seconds (and on the last step) to stderr,
    so that stdout stays free for a command's machine-readable result.
    """

    def __init__(self, total: int, description: str, *, plain: bool | None = None, every_s: float = 5.0):
        self.total = total
        self.description = description
        self.plain = (not sys.stderr.isatty()) if plain is None else plain
        self.every_s = every_s
        self._last = 0.0
        self._progress: Progress | None = None
        self._task = None

    def __enter__(self) -> TrainingProgress:
        if not self.plain:
            self._progress = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeRemainingColumn(),
                TextColumn("{task.fields[metrics]}"),
                console=Console(stderr=True),
                transient=False,
            )
            self._progress.__enter__()
            self._task = self._progress.add_task(self.description, total=self.total, metrics="")
        return self

    def update(self, step: int, **metrics: Any) -> None:
        if self._progress is not None:
            self._progress.update(self._task, completed=step, metrics=_fmt(metrics))
            return
        now = time.monotonic()
        if now - self._last >= self.every_s or step >= self.total:
            self._last = now
            print(f"[{self.description}] step {step}/{self.total} {_fmt(metrics)}", file=sys.stderr, flush=True)

    def log(self, message: str) -> None:
        if self._progress is not None:
            self._progress.console.print(message)
        else:
            print(f"[{self.description}] {message}", file=sys.stderr, flush=True)

    def __exit__(self, *exc: Any) -> None:
        if self._progress is not None:
            self._progress.__exit__(*exc)
