"""`graspnerf optimize` and `graspnerf evaluate`: options -> graspnerf_cli.grasping."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import console, err_console, handle_errors, print_json
from ..common.errors import UsageError
from ..models import resolve_model
from . import options


class MethodChoice(str, Enum):
    gradient = "gradient"
    random = "random"
    cem = "cem"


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


MODEL_OPTION = options.model()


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


def _log(quiet: bool):
    return (lambda msg: None) if quiet else (lambda msg: err_console.print(msg, highlight=False, soft_wrap=True))


@handle_errors
@options.optimiser_options(help={"record": "Steps after which the top five are kept (8,12,16)."})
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
    method: MethodChoice | None = typer.Option(None, "--method", help="gradient (default), random or cem."),
    opt: dict = None,  # type: ignore[assignment]  # the optimiser options (options.OPTIMISER)
    out: Path | None = typer.Option(None, "--out", help="Write the grasps: FILE.json, or FILE.h5 for many scenes."),
    png: Path | None = typer.Option(
        None, "--png", help="Draw the top five on the images (an observation, or --data with one --scenes N)."
    ),
    force: bool = options.force("Redo even if --out holds this exact result."),
    device: str = options.device(),
    json_out: bool = options.json("Print the grasps as JSON on stdout."),
) -> None:
    """Optimise grasp poses (world frame) by gradient ascent on Θ, for dataset scenes or an observation."""
    from ..grasping.search.grasps import optimize_grasps

    cfg = options.optimize_config(opt, method=method)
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
@options.optimiser_options(help={"seed": "Seed of the initial candidates (scene i: seed + i)."})
def evaluate(
    model: str | None = MODEL_OPTION,  # type: ignore[assignment]
    data: str = typer.Option(..., "--data", help="Labelled test dataset REF (with ground-truth top faces)."),
    method: MethodChoice | None = typer.Option(
        None, "--method", help="gradient (paper, default), random (best initial candidate), cem."
    ),
    scenes: str | None = typer.Option(None, "--scenes", help="Scene indices, e.g. 0,3,5 (default: all)."),
    opt: dict = None,  # type: ignore[assignment]  # the optimiser options (options.OPTIMISER)
    out: Path | None = typer.Option(
        None, "--out", help="Eval run folder. Default: runs/eval/<model>--<data>--<method>-<views>v."
    ),
    force: bool = options.force("Redo even if an identical eval run exists; start an interrupted one over."),
    device: str = options.device(),
    json_out: bool = options.json("Print the eval manifest as JSON on stdout."),
) -> None:
    """Optimise on every scene of a test dataset; record best-success and lowest-from-5 errors (mm).

    Every finished scene is kept in the run folder: after an interruption, the same command continues
    at the first missing scene (one process; under torchrun a re-run starts again).

    Under `torchrun --nproc-per-node N -m graspnerf_cli evaluate ...` the scenes are split over the N
    processes and rank 0 writes the one eval run. The last line on stdout is the run folder.
    """
    from ..grasping.evaluation.evaluate import EvaluateRequest, summary_lines
    from ..grasping.evaluation.evaluate import evaluate as run_evaluate

    cfg = options.optimize_config(opt, method=method)
    req = EvaluateRequest(
        model=resolve_model(model, _log(json_out)), data=data, config=cfg, out=out,
        preset=options.base_preset(opt["preset"].value), scenes=_scenes(scenes), force=force, device=device,
        log=_log(json_out), progress=not json_out,
    )  # fmt: skip
    result = run_evaluate(req)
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
