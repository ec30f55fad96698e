"""The `graspnerf` command line. Thin: each command parses options and calls one library function."""

from __future__ import annotations

import os
import sys

# Before torch loads its OpenMP runtime: spinning worker threads make torch several times slower
# whenever another process shares the cores (measured in docs/EVALUATION.md); passive waiting
# costs nothing on an idle machine. A user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import typer  # noqa: E402
import typer.core  # noqa: E402

from . import __version__
from .commands import baselines as baseline_commands
from .commands import data as data_commands
from .commands import execute as execute_commands
from .commands import grasp as grasp_commands
from .commands import models as models_commands
from .commands import nerf as nerf_commands
from .commands import optimize as optimize_commands
from .commands import report as report_commands
from .commands import runs as runs_commands
from .commands import schema as schema_commands
from .commands import view as view_commands

app = typer.Typer(
    name="graspnerf",
    help=(
        "Grasp pose optimization on a NeRF that approximates grasp success.\n\n"
        "Pipeline: gen-scenes -> pretrain -> transfer -> optimize / evaluate -> report."
    ),
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=True,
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
    baseline_commands,
    optimize_commands,
    execute_commands,
    report_commands,
    runs_commands,
    models_commands,
    schema_commands,
    view_commands,
):
    module.register(app)


EXAMPLES: dict[str, str | tuple[str, ...]] = {
    "gen-scenes": "graspnerf gen-scenes --set B --episodes 20 --split train   # prints multi-B-train@v1",
    "pretrain": "graspnerf pretrain --data multi-A-train --preset cpu   # prints the run folder",
    "render": "graspnerf render --model runs/nerf/multi-A-train--cpu --data multi-A-test --scene 0 --png fig2.png",
    "transfer": "graspnerf transfer --backbone runs/nerf/multi-A-train--cpu --data multi-B-train --preset cpu",
    "ensemble": "graspnerf ensemble --model runs/fused-s0 --model runs/fused-s1 --out runs/fused-x2",
    "train-baseline": "graspnerf train-baseline transporter --data multi-B-train --preset cpu   # prints the run folder",
    "heatmap": "graspnerf heatmap --model runs/grasp/M --data multi-B-test --scene 0 --png fig3.png",
    "optimize": "graspnerf optimize --observation examples/scene0 --png grasps.png   # the shipped general model",
    "evaluate": "graspnerf evaluate --model runs/grasp/M --data multi-B-test --views 3   # prints the eval run folder",
    "execute": "graspnerf execute --data multi-B-test --scene 0 --grasp 0.596 0.027 0.02 --json",
    "declutter": "graspnerf declutter --model runs/grasp/M --set B --episodes 10   # GSR and DR",
    "report": "graspnerf report runs/eval --format markdown --figures figures/",
    "view": (
        "graspnerf view --data single-test --scene 0 --save scene0.rrd && rerun scene0.rrd",
        "graspnerf view --eval runs/eval/M--single-test--gradient-3v --scene 0 --spawn",
        "graspnerf view --declutter runs/declutter/M--B--gradient-3v --episode 2 --save ep2.rrd",
    ),
    "datasets list": "graspnerf datasets list --json",
    "datasets show": "graspnerf datasets show multi-B-train --scene 0 --png scene.png",
    "datasets verify": "graspnerf datasets verify multi-B-train@v1",
    "datasets export-observation": "graspnerf datasets export-observation multi-B-test --scene 0 --out obs0",
    "models list": "graspnerf models list",
    "schema export": "graspnerf schema export --out schemas",
    "schema check": "graspnerf schema check",
    "runs list": "GRASPNERF_RUNS=quickstart-out/runs graspnerf runs list",
}


def _add_examples(typer_app: typer.Typer, prefix: str = "") -> None:
    """Every command's help ends with its examples (Typer's epilog), one line each.

    tests/test_help_examples.py checks every example that a --help shows."""
    for info in typer_app.registered_commands:
        name = info.name or (info.callback.__name__ if info.callback else "")
        examples = EXAMPLES.get(f"{prefix}{name}")
        if examples and not info.epilog:
            examples = (examples,) if isinstance(examples, str) else examples
            info.epilog = "\n\n".join(f"Example: {e}" for e in examples)
    for group in typer_app.registered_groups:
        _add_examples(group.typer_instance, f"{prefix}{group.name} ")


_add_examples(app)


def _flag_type(self, ctx):  # a boolean flag takes no value: show no type (was "--force <bool>")
    return None if getattr(self, "is_flag", False) and not getattr(self, "count", False) else _plain_type(self, ctx)


_plain_type = typer.core.TyperOption.display_type_rich
typer.core.TyperOption.display_type_rich = _flag_type


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    return f"warning: {message}\n"  # a user needs the message, not the library line that raised it


def main() -> None:
    import warnings

    warnings.formatwarning = _one_line_warning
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
