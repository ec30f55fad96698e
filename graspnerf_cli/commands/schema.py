"""`graspnerf schema export|check`: the JSON Schemas of every manifest, generated from the models."""

from __future__ import annotations

from pathlib import Path

import typer

from ..common.cli_support import console, handle_errors
from ..common.errors import ValidationError
from .schema_export import export_schemas, stale_schemas

schema_app = typer.Typer(help="Export or check the JSON Schemas of the manifests (schemas/).", no_args_is_help=True)


@schema_app.command("export")
@handle_errors
def export(
    out: Path = typer.Option(Path("schemas"), "--out", help="Folder to write the *.schema.json files into."),
) -> None:
    """Write the JSON Schema of every manifest model into OUT."""
    for path in export_schemas(out):
        console.print(f"wrote {path}")


@schema_app.command("check")
@handle_errors
def check(
    out: Path = typer.Option(Path("schemas"), "--out", help="Folder holding the committed schemas."),
) -> None:
    """Exit 2 if the schemas in OUT differ from what the code would export."""
    stale = stale_schemas(out)
    if stale:
        raise ValidationError(
            f"schemas out of date: {', '.join(stale)}", hint="run `graspnerf schema export` and commit schemas/"
        )
    console.print("schemas are up to date")


def register(app: typer.Typer) -> None:
    app.add_typer(schema_app, name="schema")
