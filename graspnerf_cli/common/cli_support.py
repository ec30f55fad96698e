"""Helpers for the thin CLI layer: consoles, error handling, JSON output."""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from .errors import GraspNerfError, storage_failure

# Piped or redirected output is for programs and files: never wrapped at 80 columns.
_PIPED = not sys.stdout.isatty()
console = Console(soft_wrap=_PIPED, width=240 if _PIPED else None)
err_console = Console(stderr=True)

F = TypeVar("F", bound=Callable[..., Any])


def handle_errors(func: F) -> F:
    """Turn a GraspNerfError into a one-line message on stderr and its exit code."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except GraspNerfError as exc:
            _print_error(exc)
            raise typer.Exit(code=exc.exit_code) from exc
        except OSError as exc:
            full = storage_failure(exc, getattr(exc, "filename", None) or "an output file")
            if full is None:
                raise
            _print_error(full)
            raise typer.Exit(code=full.exit_code) from exc
        except KeyboardInterrupt:
            err_console.print("[bold red]interrupted[/]: nothing half-written was left; re-run to continue")
            raise typer.Exit(code=130) from None

    return wrapper  # type: ignore[return-value]


def _print_error(exc: GraspNerfError) -> None:
    # The message is plain text: escape it, or rich eats anything in [brackets] as markup.
    text = escape(exc.one_line()).replace("\n", " ")
    err_console.print(f"[bold red]error:[/] {text}", highlight=False, soft_wrap=True)


def print_json(obj: Any) -> None:
    """Machine-readable output on stdout, one JSON document."""
    sys.stdout.write(json.dumps(obj, indent=2, default=str) + "\n")
    sys.stdout.flush()


def interactive() -> bool:
    """Whether to draw rich progress bars (stderr is a terminal) or plain log lines (pipes, CI).

    Bars go to stderr, so `gen-scenes ... > ref.txt` still shows one."""
    return sys.stderr.isatty()
