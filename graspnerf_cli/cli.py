"""The `graspnerf` command line. Thin: each command parses options and calls one library function."""

from __future__ import annotations

import os
import sys

# Before torch loads its OpenMP runtime: spinning worker threads make torch several times slower
# whenever another process shares the cores (measured in docs/EVALUATION.md); passive waiting
# costs nothing on an idle machine. A user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import typer  # noqa: E402

from . import __version__
from .commands import data as data_commands
from .commands import grasp as grasp_commands
from .commands import nerf as nerf_commands
from .commands import optimize as optimize_commands
from .commands import report as report_commands
from .commands import schema as schema_commands

app = typer.Typer(
    name="graspnerf",
    help=(
        "Grasp pose optimization on a NeRF that approximates grasp success.\n\n"
        "Pipeline: gen-scenes -> pretrain -> transfer -> optimize / evaluate -> report."
    ),
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode="rich",
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"graspnerf {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """Grasp pose optimization on a NeRF that approximates grasp success."""


for module in (
    data_commands,
    nerf_commands,
    grasp_commands,
    optimize_commands,
    report_commands,
    schema_commands,
):
    module.register(app)


def main() -> None:
    try:
        app()
    except SystemExit as exc:
        shardio = sys.modules.get("graspnerf_cli.data.shardio")
        if shardio is not None and shardio.HDF5_WRITE_FAILED:
            # The error line is printed; skip HDF5's exit handler, which crashes on the failed file.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(exc.code if isinstance(exc.code, int) else 1)
        raise


if __name__ == "__main__":
    main()
