"""`graspnerf report RUN...`: the paper's Table 1 (and figures) from eval runs."""

from __future__ import annotations

import sys
from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import console, handle_errors


class FormatChoice(str, Enum):
    table = "table"
    markdown = "markdown"
    csv = "csv"
    json = "json"


@handle_errors
def report(
    runs: list[Path] = typer.Argument(..., help="Eval run folders, or folders holding eval runs."),
    fmt: FormatChoice = typer.Option(FormatChoice.table, "--format", help="table (rich), markdown, csv or json."),
    step: int | None = typer.Option(None, "--step", help="Recorded step to tabulate (default: the last, 16)."),
    out: Path | None = typer.Option(None, "--out", help="Also write the table (in --format) to this file."),
    figures: Path | None = typer.Option(None, "--figures", help="Write PNG figures (Fig. 4, 5, 6) into this folder."),
    scene: int | None = typer.Option(None, "--scene", help="Scene for the trajectory figure (default: the first)."),
) -> None:
    """Print Table 1 (best-success and lowest-from-5, mean mm; best of each row in bold)."""
    from ..common.atomic import write_text_atomic
    from ..reporting.runs import load_eval_runs
    from ..reporting.table import build_tables, render, to_markdown

    loaded = load_eval_runs(runs)
    tables = build_tables(loaded, step=step)
    rendered = render(tables, fmt.value)
    if isinstance(rendered, str):
        sys.stdout.write(rendered)
        sys.stdout.flush()
    else:
        from rich.console import Console

        wide = Console(width=max(console.width, 132))  # eight columns of numbers: never truncate the labels
        for t in rendered:
            wide.print(t)
    if out is not None:
        write_text_atomic(out, rendered if isinstance(rendered, str) else to_markdown(tables))
    if figures is not None:
        from ..reporting.figures import write_figures

        for path in write_figures(loaded, figures, scene=scene):
            print(f"wrote {path}", file=sys.stderr)


def register(app: typer.Typer) -> None:
    app.command("report")(report)
