"""Helpers for the thin CLI layer: consoles, error handling, JSON output."""

from __future__ import annotations

import functools
import json
import os
import shlex
import sys
from collections.abc import Callable
from typing import Any, TypeVar

import typer
from rich.console import Console
from rich.markup import escape

from .errors import GraspNerfError, storage_failure

# Piped or redirected output is for programs and files: never wrapped at 80 columns (log lines stay
# whole, e.g. `graspnerf declutter ... > log 2>&1`); tables get a wide page instead.
_PIPED = not sys.stdout.isatty()
_ERR_PIPED = not sys.stderr.isatty()
console = Console(soft_wrap=_PIPED, width=240 if _PIPED else None)
err_console = Console(stderr=True, soft_wrap=_ERR_PIPED, width=240 if _ERR_PIPED else None)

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
            if os.environ.get("RANK", "0") == "0":  # under torchrun, rank 0 speaks for all
                text = escape(
                    interrupt_message(
                        _command_path(func, sys.argv[1:]), sys.argv[1:], int(os.environ.get("WORLD_SIZE", "1"))
                    )
                )
                err_console.print(f"[bold red]interrupted[/]: {text}", highlight=False, soft_wrap=True)
            raise typer.Exit(code=130) from None

    return wrapper  # type: ignore[return-value]


# What each stage keeps when it is interrupted, and how it continues (every other command keeps nothing).
_KEEPS_ON_RERUN = {
    "gen-scenes": ("the finished shards are kept", "continues with the missing shards"),
    "evaluate": ("the finished scenes are kept in the run folder", "continues at the first missing scene"),
}
_KEEPS_WITH_RESUME = {"pretrain", "transfer", "train-baseline"}


def interrupt_message(command: str | None, argv: list[str], world_size: int = 1) -> str:
    """What an interrupted ``command`` (its path below ``graspnerf``, e.g. "evaluate") left, and the exact
    command that continues it: ``argv`` (the arguments after the program) when they are that command's,
    without ``--force`` (which would start over) and, for a training stage, with ``--resume``."""
    name = command or "the command"
    parts = (command or "").split()
    own = bool(parts) and argv[: len(parts)] == parts
    args = [a for a in argv if a != "--force"] if own else []
    if command in _KEEPS_WITH_RESUME and "--resume" not in args:
        args.append("--resume")
    if own:
        line = shlex.join(args)
        rerun = f"`torchrun ... -m graspnerf_cli {line}`" if world_size > 1 else f"`graspnerf {line}`"
    else:
        rerun = f"`graspnerf {name}` with the same options" + (
            " and --resume" if command in _KEEPS_WITH_RESUME else " (without --force)"
        )
    if command == "evaluate" and world_size > 1:
        return (
            "evaluate over several processes keeps no finished scenes, so re-running it starts again; "
            "run it as one process (without torchrun) to continue after an interruption"
        )
    if command in _KEEPS_ON_RERUN:
        kept, how = _KEEPS_ON_RERUN[command]
        return f"{kept}; {rerun} {how}"
    if command in _KEEPS_WITH_RESUME:
        return (
            f"the last checkpoint is kept; {rerun} continues from it, redoing the steps since "
            "(without a checkpoint yet, the run starts again)"
        )
    return f"nothing half-written was left; {name} keeps no partial work, so re-running it starts again"


def _command_path(func: Callable[..., Any], argv: list[str]) -> str:
    """The running command below the program name ("evaluate", "datasets verify"): the command function's
    name as the CLI spells it, with its group when ``argv`` names one."""
    name = func.__name__.removesuffix("_cmd").replace("_", "-")
    if len(argv) > 1 and argv[1] == name and argv[0] != name and not argv[0].startswith("-"):
        return f"{argv[0]} {name}"
    return name


def _print_error(exc: GraspNerfError) -> None:
    # The message is plain text: escape it, or rich eats anything in [brackets] as markup.
    text = escape(exc.one_line()).replace("\n", " ")
    err_console.print(f"[bold red]error:[/] {text}", highlight=False, soft_wrap=True)


def print_json(obj: Any) -> None:
    """Machine-readable output on stdout, one JSON document."""
    sys.stdout.write(json.dumps(obj, indent=2, default=str) + "\n")
    sys.stdout.flush()


def report_run(result: Any, json_out: bool, holds: str, done: Callable[[], str]) -> None:
    """How a command that makes one run ends (transfer, ensemble, train-baseline): with --json the
    run's document on stdout; otherwise one line on stderr, "skipped" when the folder already
    ``holds`` that run, else ``done()``, and the run folder as the last line on stdout."""
    if json_out:
        print_json(result.doc)
        return
    if result.skipped:
        err_console.print(f"[yellow]skipped[/]: {result.run} already holds {holds} (pass --force to redo it)")
    else:
        err_console.print(done(), highlight=False)
    typer.echo(str(result.run))  # the last line on stdout is the run folder


def interactive() -> bool:
    """Whether to draw rich progress bars (stderr is a terminal) or plain log lines (pipes, CI).

    Bars go to stderr, so `gen-scenes ... > ref.txt` still shows one."""
    return sys.stderr.isatty()
