"""`graspnerf optimize` and `graspnerf evaluate`: options -> graspnerf_cli.grasping."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import console, err_console, handle_errors, print_json
from ..common.errors import UsageError
from ..models import resolve_model
from .choices import PRECISION_HELP, PrecisionChoice, config_options, model_option, preset_choice


class MethodChoice(str, Enum):
    gradient = "gradient"
    random = "random"
    cem = "cem"


PresetChoice = preset_choice("optimize")
CONFIG_OPTION, OVERRIDE_OPTION = config_options()


def _views(views: int | None) -> int | None:
    if views is not None and views not in (1, 3):
        raise UsageError(f"--views {views} is not 1 or 3", hint="1: Θ(g, o_1); 3: Σ_i Θ(g, o_i)")
    return views


def _scenes(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        chosen = [int(s) for s in text.split(",") if s.strip()]
    except ValueError as exc:
        raise UsageError(
            f"--scenes {text!r} is not a comma-separated list of indices", hint="e.g. --scenes 0,3,5"
        ) from exc
    if not chosen:
        raise UsageError(f"--scenes {text!r} names no scene", hint="e.g. --scenes 0,3,5, or leave it out for all")
    twice = sorted({i for i in chosen if chosen.count(i) > 1})
    if twice:
        raise UsageError(
            f"--scenes {text!r} names scene {', '.join(map(str, twice))} more than once",
            hint="each scene once: a repeated scene would count twice in the mean",
        )
    return chosen


MODEL_OPTION = model_option()
OPT_PRESET_HELP = (
    "smoke: 256 candidates; cpu: 2048, halving 2,4,6,8, polish 4 mm; paper: 8192; quick: the quickstart's (cpu, 4096)."
)
HALVING_HELP = (
    "Successive halving: after each listed step drop the lower-scoring half, e.g. 2,4,6,8; 'off' = none "
    "(cpu preset: 2,4,6,8 for gradient ascent)."
)
POLISH_HELP = (
    "After the last step, move the 5 best to Θ's maximum on their line along d within ± this many mm "
    "(0.25 mm spacing; cpu preset: 4; 0: the paper)."
)


def _config(preset: str, config: Path | None, override: list[str], **flags):
    """The OptimizeConfig of ``--preset`` (any optimize preset of the registry) < --config < --override < flags."""
    from ..presets import build_config

    return build_config("optimize", preset, config_file=config, overrides=override, **flags)


def _top_table(where: str, sc):
    """The last recorded top five as a table: rank, position, Θ, approach direction."""
    from rich.table import Table

    top = sc.top
    table = Table(title=f"{where}: top grasps (world frame; 1 = the grasp to execute)")
    for col in ("rank", "x (m)", "y (m)", "z (m)", "Θ", "approach d"):
        table.add_column(col, justify="right")
    for rank, g in enumerate(top, 1):
        d = ", ".join(f"{c:.0f}" for c in g.d)
        table.add_row(str(rank), *(f"{c:.4f}" for c in g.x), f"{g.score:.3f}", f"({d})")
    return table


def _base_preset(preset: str) -> str:
    """The base preset a registry preset starts from: what evaluate and declutter record."""
    from ..presets import get_preset

    return get_preset("optimize", preset).base


def _log(quiet: bool):
    return (lambda msg: None) if quiet else (lambda msg: err_console.print(msg, highlight=False, soft_wrap=True))


@handle_errors
def optimize(
    model: str | None = MODEL_OPTION,  # type: ignore[assignment]
    data: str | None = typer.Option(None, "--data", help="Dataset REF whose scenes to optimise on."),
    scenes: str | None = typer.Option(None, "--scenes", help="Scene indices, e.g. 0,3,5 (default: all)."),
    observation: list[Path] = typer.Option(
        [],
        "--observation",
        help="An observation folder (images + cameras.json), or image files (PNG/JPG) plus one camera file "
        "(.json/.npz with K, extrinsics); docs/OBSERVATION.md.",
    ),
    assume_order: bool = typer.Option(
        False,
        "--assume-order",
        help="Take the observation's image files in the order given when the camera file names none.",
    ),
    rescale_k: bool = typer.Option(
        False, "--rescale-k", help="Scale K to the observation's images when they are another size than K's."
    ),
    views: int | None = typer.Option(None, "--views", help="Objective: 1 = Θ(g, o_1); 3 = Σ_i Θ(g, o_i) (default)."),
    method: MethodChoice | None = typer.Option(None, "--method", help="gradient (default), random or cem."),
    candidates: int | None = typer.Option(None, "--candidates", help="Initial candidates (paper: 8192)."),
    steps: int | None = typer.Option(None, "--steps", help="Optimisation steps (paper: 16)."),
    record: str | None = typer.Option(None, "--record", help="Steps after which the top five are kept (8,12,16)."),
    lr: float | None = typer.Option(None, "--lr", help="Adam learning rate at step 0 (paper: 0.05)."),
    decay: float | None = typer.Option(None, "--decay", help="Learning-rate factor per step (paper: 0.8)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the initial candidates."),
    halving: str | None = typer.Option(None, "--halving", help=HALVING_HELP),
    nms_mm: float | None = typer.Option(None, "--nms-mm", help="Top five at least this many mm apart (0: paper)."),
    polish_mm: float | None = typer.Option(None, "--polish-mm", help=POLISH_HELP),
    precision: PrecisionChoice | None = typer.Option(None, "--precision", help=PRECISION_HELP + " Default: auto."),
    preset: PresetChoice = typer.Option(PresetChoice("cpu"), "--preset", help=OPT_PRESET_HELP),  # type: ignore[valid-type]
    config: Path | None = CONFIG_OPTION,  # type: ignore[assignment]
    override: list[str] = OVERRIDE_OPTION,  # type: ignore[assignment]
    out: Path | None = typer.Option(None, "--out", help="Write the grasps: FILE.json, or FILE.h5 for many scenes."),
    png: Path | None = typer.Option(
        None, "--png", help="Draw the top five on the images (an observation, or --data with one --scenes N)."
    ),
    force: bool = typer.Option(False, "--force", help="Redo even if --out holds this exact result."),
    device: str = typer.Option("auto", "--device", help="auto, cpu, cuda, cuda:N."),
    json_out: bool = typer.Option(False, "--json", help="Print the grasps as JSON on stdout."),
) -> None:
    """Optimise grasp poses (world frame) by gradient ascent on Θ, for dataset scenes or an observation."""
    from ..grasping.grasps import optimize_grasps

    cfg = _config(
        preset.value, config, override, views=_views(views), method=method.value if method else None,
        candidates=candidates, steps=steps, record=record, lr=lr, decay=decay, seed=seed, halving=halving,
        nms_mm=nms_mm, polish_mm=polish_mm, precision=precision.value if precision else None,
    )  # fmt: skip
    output, status = optimize_grasps(
        resolve_model(model, _log(json_out)), cfg, data_ref=data, scenes=_scenes(scenes),
        observation=observation or None, out=out, force=force, device=device, log=_log(json_out), png=png,
        assume_order=assume_order, rescale_k=rescale_k,
    )  # fmt: skip
    if json_out:
        print_json(output.model_dump(mode="json"))
        return
    for sc in output.scenes:
        b = sc.best
        where = "observation" if sc.scene is None else f"scene {sc.scene}"
        if len(output.scenes) > 1:
            console.print(
                f"{where}: best grasp x = ({b.x[0]:.4f}, {b.x[1]:.4f}, {b.x[2]:.4f}) m, "
                f"d = ({b.d[0]:.0f}, {b.d[1]:.0f}, {b.d[2]:.0f}), Θ = {b.score:.3f}",
                highlight=False,
            )
        else:
            console.print(_top_table(where, sc))
    written = [str(p) for p in (png, out) if p is not None]
    if written:  # the last line on stdout is the file written (--out when given)
        typer.echo(written[-1])


@handle_errors
def evaluate(
    model: str | None = MODEL_OPTION,  # type: ignore[assignment]
    data: str = typer.Option(..., "--data", help="Labelled test dataset REF (with ground-truth top faces)."),
    views: int | None = typer.Option(None, "--views", help="Objective: 1 = Θ(g, o_1); 3 = Σ_i Θ(g, o_i) (default)."),
    method: MethodChoice | None = typer.Option(
        None, "--method", help="gradient (paper, default), random (best initial candidate), cem."
    ),
    scenes: str | None = typer.Option(None, "--scenes", help="Scene indices, e.g. 0,3,5 (default: all)."),
    candidates: int | None = typer.Option(None, "--candidates", help="Initial candidates (paper: 8192)."),
    steps: int | None = typer.Option(None, "--steps", help="Optimisation steps (paper: 16)."),
    record: str | None = typer.Option(None, "--record", help="Recorded steps (paper: 8,12,16)."),
    lr: float | None = typer.Option(None, "--lr", help="Adam learning rate at step 0 (paper: 0.05)."),
    decay: float | None = typer.Option(None, "--decay", help="Learning-rate factor per step (paper: 0.8)."),
    seed: int | None = typer.Option(None, "--seed", help="Seed of the initial candidates (scene i: seed + i)."),
    halving: str | None = typer.Option(None, "--halving", help=HALVING_HELP),
    nms_mm: float | None = typer.Option(None, "--nms-mm", help="Top five at least this many mm apart (0: paper)."),
    polish_mm: float | None = typer.Option(None, "--polish-mm", help=POLISH_HELP),
    precision: PrecisionChoice | None = typer.Option(None, "--precision", help=PRECISION_HELP + " Default: auto."),
    preset: PresetChoice = typer.Option(PresetChoice("cpu"), "--preset", help=OPT_PRESET_HELP),  # type: ignore[valid-type]
    config: Path | None = CONFIG_OPTION,  # type: ignore[assignment]
    override: list[str] = OVERRIDE_OPTION,  # type: ignore[assignment]
    out: Path | None = typer.Option(
        None, "--out", help="Eval run folder. Default: runs/eval/<model>--<data>--<method>-<views>v."
    ),
    force: bool = typer.Option(
        False, "--force", help="Redo even if an identical eval run exists; start an interrupted one over."
    ),
    device: str = typer.Option("auto", "--device", help="auto, cpu, cuda, cuda:N."),
    json_out: bool = typer.Option(False, "--json", help="Print the eval manifest as JSON on stdout."),
) -> None:
    """Optimise on every scene of a test dataset; record best-success and lowest-from-5 errors (mm).

    Every finished scene is kept in the run folder: after an interruption, the same command continues
    at the first missing scene (one process; under torchrun a re-run starts again).

    Under `torchrun --nproc-per-node N -m graspnerf_cli evaluate ...` the scenes are split over the N
    processes and rank 0 writes the one eval run. The last line on stdout is the run folder.
    """
    from ..grasping.evaluate import evaluate as run_evaluate
    from ..grasping.evaluate import summary_lines

    cfg = _config(
        preset.value, config, override, views=_views(views), method=method.value if method else None,
        candidates=candidates, steps=steps, record=record, lr=lr, decay=decay, seed=seed, halving=halving,
        nms_mm=nms_mm, polish_mm=polish_mm, precision=precision.value if precision else None,
    )  # fmt: skip
    result = run_evaluate(
        resolve_model(model, _log(json_out)), data, out, cfg, preset=_base_preset(preset.value), scenes=_scenes(scenes), force=force, device=device,
        log=_log(json_out), progress=not json_out,
    )  # fmt: skip
    if not result.main_process:
        return  # under torchrun only rank 0 reports
    if json_out:
        print_json(result.doc)
        return
    if result.skipped:
        console.print("[yellow]skipped[/]: identical eval run exists (pass --force to redo it)")
    for line in summary_lines(result.manifest):
        console.print(line, highlight=False)
    typer.echo(str(result.run))  # the last line on stdout is the eval run folder


def register(app: typer.Typer) -> None:
    app.command("optimize")(optimize)
    app.command("evaluate")(evaluate)
