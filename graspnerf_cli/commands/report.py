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
    runs: list[Path] = typer.Argument(..., help="Eval or declutter run folders, or folders holding them."),
    fmt: FormatChoice = typer.Option(FormatChoice.table, "--format", help="table (rich), markdown, csv or json."),
    step: int | None = typer.Option(None, "--step", help="Recorded step to tabulate (default: the last, 16)."),
    out: Path | None = typer.Option(None, "--out", help="Also write the table (in --format) to this file."),
    figures: Path | None = typer.Option(None, "--figures", help="Write PNG figures (Fig. 4, 5, 6) into this folder."),
    scene: int | None = typer.Option(None, "--scene", help="Scene for the trajectory figure (default: the first)."),
    episode: int = typer.Option(0, "--episode", min=0, help="Declutter episode for the episode-strip figure."),
) -> None:
    """Print Table 1 (best-success and lowest-from-5, mean mm; best of each row in bold) and the seal rates
    from eval runs, and the GSR/DR table from declutter runs."""
    from ..common.outputs import check_output_file, check_output_folder, output_path
    from ..reporting import declutter as declutter_report
    from ..reporting import seal as seal_report
    from ..reporting.runs import load_eval_runs
    from ..reporting.table import build_tables, render, report_header, to_markdown

    if out is not None:
        check_output_file(out, "--out")  # before any work; checked again as it is written
    if figures is not None:
        check_output_folder(figures, "--figures")
    eval_paths, declutter_runs = declutter_report.split_runs(runs)
    loaded = load_eval_runs(eval_paths) if eval_paths or not declutter_runs else []
    if figures is not None and scene is not None:
        from ..reporting.figures import trajectory_source

        trajectory_source(loaded, scene)  # a scene the runs do not hold: exit 2 before anything is printed
    tables = build_tables(loaded, step=step) if loaded else []
    rendered = render(tables, fmt.value) if loaded else None
    if fmt is FormatChoice.markdown and rendered is not None:
        rendered = report_header(tables) + rendered  # preset, scenes, views, commit and date
    seals = seal_report.render(tables, fmt.value)
    extra = declutter_report.render(declutter_runs, fmt.value) if declutter_runs else None
    if fmt is FormatChoice.json and loaded and declutter_runs:
        import json

        doc = {"table1": json.loads(rendered), "declutter": json.loads(extra)}
        rendered, extra = json.dumps(doc, indent=2) + "\n", None
    from rich.console import Console

    wide = Console(width=max(console.width, 132))  # eight columns of numbers: never truncate the labels
    text_parts = []
    for part in (rendered, seals, extra):
        if part is None:
            continue
        if isinstance(part, str):
            sys.stdout.write(part)
            sys.stdout.flush()
            text_parts.append(part)
        else:
            for t in part if isinstance(part, list) else [part]:
                wide.print(t)
    if out is not None:
        if fmt is FormatChoice.table:
            text_parts = [report_header(tables) + to_markdown(tables)] if loaded else []
            if seals is not None:
                text_parts.append(seal_report.to_markdown(tables))
            if declutter_runs:
                text_parts.append(declutter_report.to_markdown(declutter_runs))
        with output_path(out, "--out") as tmp:
            tmp.write_text("\n".join(text_parts), encoding="utf-8")
    if figures is not None and loaded:
        from ..reporting.figures import write_figures

        for path in write_figures(loaded, figures, scene=scene):
            print(f"wrote {path}", file=sys.stderr)
    if figures is not None and declutter_runs:
        from ..reporting.episode_strip import write_strips

        strips = write_strips(declutter_runs, figures, episode=episode, log=lambda s: print(s, file=sys.stderr))
        for path in [declutter_report.success_figure(declutter_runs, figures), *strips]:
            print(f"wrote {path}", file=sys.stderr)


def register(app: typer.Typer) -> None:
    app.command("report")(report)
