"""`graspnerf train-baseline transporter`: options -> graspnerf_cli.baselines.train_pick."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import handle_errors, report_run
from . import options


class BaselineChoice(str, Enum):
    transporter = "transporter"


PresetChoice = options.preset_choice("train-baseline")


@handle_errors
def train_baseline(
    baseline: BaselineChoice = typer.Argument(..., help="Which baseline: transporter (a pick FCN on a heightmap)."),
    data: str = typer.Option(..., "--data", help="Training dataset REF with depth and demonstrated grasps."),
    preset: PresetChoice = options.preset(PresetChoice, options.preset_help("train-baseline")),  # type: ignore[valid-type]
    config: Path | None = options.config(),
    override: list[str] = options.override(),
    out: Path | None = typer.Option(
        None, "--out", help="Run folder. Default: runs/baselines/transporter--<data>--<preset>[--<N>demos]."
    ),
    demos: int | None = typer.Option(None, "--demos", help="Train on the first N scenes only (default: all)."),
    set_: list[str] = options.deprecated_set(),
    resume: bool = options.resume(),
    force: bool = options.force(),
    device: str = options.device(),
    json_out: bool = options.json("Print the result as JSON on stdout."),
) -> None:
    """Train a baseline grasp model; `transporter`: Ravens' pick network on the fused RGB-D heightmap."""
    from ..baselines.train_pick import PickRequest, train_pick

    cfg = options.stage_config("train-baseline", preset, config, override, set_)
    req = PickRequest(
        data=data, config=cfg, out=out, demos=demos, resume=resume, force=force, device=device,
        plain=True if json_out else None,
    )  # fmt: skip
    result = train_pick(req)

    def done() -> str:
        m = result.manifest
        return (
            f"[green]{result.status}[/] {result.run} ({m.steps} steps, loss {m.final_loss:.3f}, "
            f"training-set argmax error {m.train_top1_mm:.1f} mm, {m.wall_time_s:.0f} s)"
        )

    report_run(result, json_out, "this run", done)


def register(app: typer.Typer) -> None:
    app.command("train-baseline")(train_baseline)
