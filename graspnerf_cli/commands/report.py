"""CLI commands (stub; filled in by the stage that owns it)."""

import typer


def register(app: typer.Typer) -> None:
    pass
