"""`graspnerf models list`: the grasp models shipped inside the package."""

from __future__ import annotations

import typer

from ..common.cli_support import console, handle_errors, print_json
from . import options

models_app = typer.Typer(help="The grasp models shipped inside the package.", no_args_is_help=True)

TASKS = ("single-test", "multi-A-test", "multi-B-test", "multi-C-test")


@models_app.command("list")
@handle_errors
def list_cmd(
    json_out: bool = options.json("Print the models' cards as JSON on stdout."),
) -> None:
    """The shipped models, with the test numbers they were shipped with; `--model NAME` uses one."""
    from rich.table import Table

    from ..models import DEFAULT_MODEL, shipped_models

    rows = shipped_models()
    if json_out:
        print_json(
            [
                {"name": n, "path": str(p), "default": n == DEFAULT_MODEL, **(c.model_dump() if c else {})}
                for n, p, c in rows
            ]
        )
        return
    table = Table(title="shipped grasp models (best-success mm on the test scenes, 3 views, cpu preset)")
    for col in ("name", "description", *("so", "mo-A", "mo-B", "mo-C"), "made"):
        table.add_column(col, overflow="fold")
    for name, _, card in rows:
        if card is None:
            table.add_row(name, "(not installed)", "", "", "", "", "")
            continue
        cells = [f"{card.test[t]['best_success_mm']:.2f}" if t in card.test else "-" for t in TASKS]
        label = f"{name} (default)" if name == DEFAULT_MODEL else name
        table.add_row(label, card.description, *cells, f"{card.commit[:9]} {card.date} {card.hardware}")
    console.print(table)


def register(app: typer.Typer) -> None:
    app.add_typer(models_app, name="models")
