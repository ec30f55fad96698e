"""`graspnerf execute` and `graspnerf declutter`: options -> graspnerf_cli.grasping.{execute_scene,declutter}."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import console, err_console, handle_errors, print_json
from ..models import resolve_model
from . import options
from .data import SetChoice, parse_image_size


class DeclutterMethod(str, Enum):
    gradient = "gradient"
    random = "random"
    cem = "cem"
    oracle = "oracle"


@handle_errors
def execute(
    data: str = typer.Option(..., "--data", help="Dataset REF whose scene to rebuild (name, name@vK or folder)."),
    scene: int = typer.Option(..., "--scene", help="Scene index in the dataset."),
    grasp: tuple[float, float, float] = typer.Option(..., "--grasp", help="Grasp position X Y Z, world frame, m."),
    direction: tuple[float, float, float] = typer.Option(
        (0.0, 0.0, -1.0), "--direction", help="Unit approach direction DX DY DZ (paper: 0 0 -1)."
    ),
    config: Path | None = options.config(),
    override: list[str] = options.override(),
    json_out: bool = options.json("Print the outcome as one JSON document."),
) -> None:
    """Rebuild a dataset scene in pybullet and execute one suction grasp (guarded move, suction, lift).

    --config / --override set the gripper and protocol (GripperConfig fields, e.g. cup_radius=0.01)."""
    from ..common.overrides import resolve_config
    from ..grasping.evaluation.execute_scene import execute_on_scene
    from ..sim.gripper import REASON_TEXT, GripperConfig

    gripper = resolve_config(
        GripperConfig, [], config_file=config, overrides=override, what="gripper", example="cup_radius=0.01"
    )
    doc = execute_on_scene(data, scene, grasp, direction, gripper=gripper)
    if json_out:
        print_json(doc)
        return
    x = doc["grasp"]["x"]
    head = f"scene {doc['scene']} of {doc['dataset']}, grasp ({x[0]:.4f}, {x[1]:.4f}, {x[2]:.4f}) m: "
    if doc["success"]:
        console.print(
            head + f"[green]success[/]: lifted the {doc['object_name']} by {doc['rise']:.3f} m", highlight=False
        )
    else:
        console.print(head + f"[red]failed[/]: {REASON_TEXT[doc['reason']]}", highlight=False, soft_wrap=True)
    if doc["contact_point"] is not None:
        c = doc["contact_point"]
        on = doc["object_name"] or "the table"
        console.print(
            f"  contact at ({c[0]:.4f}, {c[1]:.4f}, {c[2]:.4f}) m on {on}, normal {doc['normal_angle_deg']:.1f}° from -d",
            highlight=False,
            soft_wrap=True,
        )


@handle_errors
@options.optimiser_options(
    "views",
    "candidates",
    "steps",
    "halving",
    "polish_mm",
    "precision",
    "preset",
    "config",
    "override",
    help={"preset": "Optimiser preset: " + options.OPT_PRESET_HELP},
)
def declutter(
    model: str | None = options.model(
        options.MODEL_HELP.replace("Default:", "Not needed for --method oracle; default:")
    ),
    object_set: SetChoice = typer.Option(..., "--set", help="Task: single (one object) or A, B, C (five objects)."),
    episodes: int = typer.Option(..., "--episodes", help="Episodes: test episodes 0..N-1 of gen-scenes --seed S."),
    seed: int = typer.Option(0, "--seed", help="Base seed of the episodes, as gen-scenes --split test --seed."),
    method: DeclutterMethod = typer.Option(
        DeclutterMethod.gradient, "--method", help="gradient, random, cem, or oracle (centre of a top face)."
    ),
    max_failures: int = typer.Option(2, "--max-failures", help="End an episode after this many failures in a row."),
    image_size: str = typer.Option("128x160", "--image-size", help="Simulator image size HxW (the model's)."),
    opt: dict = None,  # type: ignore[assignment]  # the optimiser options (options.OPTIMISER)
    out: Path | None = typer.Option(
        None, "--out", help="Run folder. Default: runs/declutter/<model>--<set>--<method>-<views>v."
    ),
    force: bool = options.force("Redo even if an identical run exists."),
    device: str = options.device(),
    json_out: bool = options.json("Print the manifest as JSON on stdout."),
) -> None:
    """Closed-loop clutter removal (VGN's protocol): render, optimise, execute the top-1 grasp, repeat."""
    from ..grasping.evaluation.declutter import DeclutterRequest, summary_lines
    from ..grasping.evaluation.declutter import declutter as run_declutter

    log = (lambda msg: None) if json_out else (lambda msg: err_console.print(msg, highlight=False))
    model_dir = Path(model) if model is not None else None
    if method is not DeclutterMethod.oracle:
        model_dir = resolve_model(model, log)
    method_name = "gradient" if method is DeclutterMethod.oracle else method.value
    cfg = options.optimize_config(opt, method=method_name)
    req = DeclutterRequest(
        model_dir, object_set.value, episodes, method.value, cfg, seed=seed, max_failures=max_failures,
        image_size=parse_image_size(image_size), out=out, preset=options.base_preset(opt["preset"].value),
        force=force, device=device, log=log,
    )  # fmt: skip
    result = run_declutter(req)
    if json_out:
        print_json(result.doc)
        return
    if result.skipped:
        console.print("[yellow]skipped[/]: identical declutter run exists (pass --force to redo it)")
    for line in summary_lines(result.manifest):
        console.print(line, highlight=False, soft_wrap=True)
    typer.echo(str(result.run))  # the last line on stdout is the declutter run folder


def register(app: typer.Typer) -> None:
    app.command("execute")(execute)
    app.command("declutter")(declutter)
