"""`graspnerf execute` and `graspnerf declutter`: options -> graspnerf_cli.grasping.{execute_scene,declutter}."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import console, err_console, handle_errors, print_json
from ..models import resolve_model
from .choices import MODEL_HELP, PRECISION_HELP, PrecisionChoice
from .data import SetChoice, parse_image_size
from .optimize import (
    CONFIG_OPTION,
    HALVING_HELP,
    OPT_PRESET_HELP,
    OVERRIDE_OPTION,
    POLISH_HELP,
    PresetChoice,
    _base_preset,
    _config,
    _views,
)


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
    config: Path | None = CONFIG_OPTION,  # type: ignore[assignment]
    override: list[str] = OVERRIDE_OPTION,  # type: ignore[assignment]
    json_out: bool = typer.Option(False, "--json", help="Print the outcome as one JSON document."),
) -> None:
    """Rebuild a dataset scene in pybullet and execute one suction grasp (guarded move, suction, lift).

    --config / --override set the gripper and protocol (GripperConfig fields, e.g. cup_radius=0.01)."""
    from ..common.overrides import resolve_config
    from ..grasping.execute_scene import execute_on_scene
    from ..sim.execute import REASON_TEXT, GripperConfig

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
def declutter(
    model: str | None = typer.Option(
        None, "--model", help=MODEL_HELP.replace("Default:", "Not needed for --method oracle; default:")
    ),
    object_set: SetChoice = typer.Option(..., "--set", help="Task: single (one object) or A, B, C (five objects)."),
    episodes: int = typer.Option(..., "--episodes", help="Episodes: test episodes 0..N-1 of gen-scenes --seed S."),
    seed: int = typer.Option(0, "--seed", help="Base seed of the episodes, as gen-scenes --split test --seed."),
    method: DeclutterMethod = typer.Option(
        DeclutterMethod.gradient, "--method", help="gradient, random, cem, or oracle (centre of a top face)."
    ),
    views: int | None = typer.Option(None, "--views", help="Objective: 1 = Θ(g, o_1); 3 = Σ_i Θ(g, o_i) (default)."),
    max_failures: int = typer.Option(2, "--max-failures", help="End an episode after this many failures in a row."),
    image_size: str = typer.Option("128x160", "--image-size", help="Simulator image size HxW (the model's)."),
    preset: PresetChoice = typer.Option(PresetChoice("cpu"), "--preset", help="Optimiser preset: " + OPT_PRESET_HELP),  # type: ignore[valid-type]
    config: Path | None = CONFIG_OPTION,  # type: ignore[assignment]
    override: list[str] = OVERRIDE_OPTION,  # type: ignore[assignment]
    candidates: int | None = typer.Option(None, "--candidates", help="Initial candidates (paper: 8192)."),
    steps: int | None = typer.Option(None, "--steps", help="Optimisation steps (paper: 16)."),
    halving: str | None = typer.Option(None, "--halving", help=HALVING_HELP),
    polish_mm: float | None = typer.Option(None, "--polish-mm", help=POLISH_HELP),
    precision: PrecisionChoice | None = typer.Option(None, "--precision", help=PRECISION_HELP + " Default: auto."),
    out: Path | None = typer.Option(
        None, "--out", help="Run folder. Default: runs/declutter/<model>--<set>--<method>-<views>v."
    ),
    force: bool = typer.Option(False, "--force", help="Redo even if an identical run exists."),
    device: str = typer.Option("auto", "--device", help="auto, cpu, cuda, cuda:N."),
    json_out: bool = typer.Option(False, "--json", help="Print the manifest as JSON on stdout."),
) -> None:
    """Closed-loop clutter removal (VGN's protocol): render, optimise, execute the top-1 grasp, repeat."""
    from ..grasping.declutter import declutter as run_declutter
    from ..grasping.declutter import summary_lines

    log = (lambda msg: None) if json_out else (lambda msg: err_console.print(msg, highlight=False))
    model_dir = Path(model) if model is not None else None
    if method is not DeclutterMethod.oracle:
        model_dir = resolve_model(model, log)
    opt = "gradient" if method is DeclutterMethod.oracle else method.value
    cfg = _config(
        preset.value, config, override, views=_views(views), method=opt, candidates=candidates, steps=steps,
        halving=halving, polish_mm=polish_mm, precision=precision.value if precision else None,
    )  # fmt: skip
    result = run_declutter(
        model_dir, object_set.value, episodes, method.value, cfg, seed=seed, max_failures=max_failures,
        image_size=parse_image_size(image_size), out=out, preset=_base_preset(preset.value), force=force, device=device, log=log,
    )  # fmt: skip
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
