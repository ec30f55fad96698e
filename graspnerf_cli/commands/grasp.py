"""`graspnerf transfer`, `graspnerf ensemble` and `graspnerf heatmap`: options -> graspnerf_cli.training.transfer,
grasping.ensemble, inference.heatmap."""

from __future__ import annotations

from pathlib import Path

import typer

from ..common.cli_support import err_console, handle_errors, print_json, report_run
from ..common.errors import UsageError
from ..models import resolve_model
from . import options

PresetChoice = options.preset_choice("transfer")
MODEL_OPTION = options.model()


def _backbone_path(text: str) -> Path | None:
    if text.strip().lower() == "none":
        return None
    path = Path(text)
    if not path.is_dir():
        raise UsageError(f"--backbone {text} is not a run folder", hint="pass a `graspnerf pretrain` run, or 'none'")
    return path


@handle_errors
def transfer(
    backbone: str = typer.Option(
        ..., "--backbone", help="Pretrain run folder whose Ω, Φ are frozen, or 'none' (no-NeRF baseline)."
    ),
    data: list[str] = typer.Option(
        ...,
        "--data",
        help="Training dataset REF (name, name@vK or folder); repeatable: the scenes of all are concatenated "
        "(same image size and workspace).",
    ),
    preset: PresetChoice = options.preset(PresetChoice, options.preset_help("transfer")),  # type: ignore[valid-type]
    config: Path | None = options.config(),
    override: list[str] = options.override(),
    out: Path | None = typer.Option(
        None, "--out", help="Run folder. Default: runs/grasp/<data>[+<data>...]--<backbone>--<preset>."
    ),
    val_data: str | None = typer.Option(
        None, "--val-data", help="Held-out dataset REF; default: hold out the last episodes of --data."
    ),
    set_: list[str] = options.deprecated_set(),
    vit_weights: Path | None = typer.Option(
        None, "--vit-weights", help="ViT initial weights (.safetensors/.pth); --backbone none only."
    ),
    precision: options.PrecisionChoice | None = options.precision(),
    resume: bool = options.resume(),
    force: bool = options.force(),
    device: str = options.device(),
    json_out: bool = options.json("Print the result as JSON on stdout."),
) -> None:
    """Train the grasp-success head Ψ on a frozen VisionNeRF (or, with --backbone none, Ω, Φ, Ψ jointly)."""
    from ..training.transfer import TransferRequest, run_transfer

    cfg = options.stage_config(
        "transfer", preset, config, override, set_, precision=precision.value if precision else None
    )
    req = TransferRequest(
        data=data[0] if len(data) == 1 else list(data), backbone=_backbone_path(backbone), config=cfg, out=out,
        val_data=val_data, vit_weights=vit_weights, resume=resume, force=force, device=device,
        plain=True if json_out else None,
    )  # fmt: skip
    result = run_transfer(req)

    def done() -> str:
        doc, held = result.doc, result.doc.get("heldout")
        line = f"[green]{result.status}[/] {result.run} ({doc['backbone_mode']}, {doc['steps']} steps, loss {doc['final_loss']:.3f})"
        if held:
            line += f"; held-out top-1 {held['top1']:.1%} (random {held['random_top1']:.2%}), mean rank {held['mean_rank']:.1f}"
        return line

    report_run(result, json_out, "this run", done)


@handle_errors
def heatmap(
    model: str | None = MODEL_OPTION,  # type: ignore[assignment]
    data: str = typer.Option(..., "--data", help="Dataset REF holding the scene."),
    scene: int = typer.Option(..., "--scene", min=0, help="Scene index in the dataset."),
    views: int = typer.Option(3, "--views", min=1, max=3, help="1: front camera only; 3: Σ over the three cameras."),
    png: Path | None = typer.Option(None, "--png", help="Output image. Default: heatmap-<data>-scene<I>.png."),
    resolution: int = typer.Option(64, "--resolution", min=4, max=512, help="Cells along the longer workspace side."),
    z: str = typer.Option("auto", "--z", help="'auto': max over heights; or a height in metres (one slice)."),
    z_levels: int = typer.Option(16, "--z-levels", min=1, max=128, help="Heights evaluated with --z auto."),
    section: bool = typer.Option(
        False,
        "--section",
        help="Also draw the objective on the vertical x-z plane through its maximum, with the top faces the "
        "plane cuts (PNG-section.png): where along d it peaks, and how far above or below the face.",
    ),
    section_at: str | None = typer.Option(
        None,
        "--section-at",
        metavar="X,Y",
        help="Put the section's plane at y = Y, centred on x = X (metres), e.g. an evaluated best candidate; "
        "implies --section.",
    ),
    device: str = options.device(),
    json_out: bool = options.json("Print the summary as JSON on stdout."),
) -> None:
    """Draw the paper's Fig. 3: the scene, Σ_i Θ(g, o_i) seen from above, and the top cells; with
    --section, also Θ on a vertical plane, which shows height errors that a view from above hides."""
    from ..inference.heatmap import render_heatmap

    if views not in (1, 3):
        raise UsageError(f"--views {views} is not 1 or 3")
    if z != "auto":
        try:
            z = float(z)
        except ValueError as exc:
            raise UsageError(f"--z {z!r} is neither 'auto' nor a number", hint="e.g. --z 0.05") from exc
    at = None
    if section_at is not None:
        try:
            x, y = (float(v) for v in section_at.split(","))
        except ValueError as exc:
            raise UsageError(
                f"--section-at {section_at!r} is not X,Y in metres", hint="e.g. --section-at 0.46,-0.09"
            ) from exc
        at = (x, y)
    log = None if json_out else (lambda msg: err_console.print(msg, highlight=False))
    summary = render_heatmap(
        resolve_model(model, log), data, scene, views=views, png=png, resolution=resolution, z=z, z_levels=z_levels, section=section,
        section_at=at, device=device,
    )  # fmt: skip
    if json_out:
        print_json(summary)
        return
    where = "on an object" if summary["max_on_object"] else "NOT on an object"
    mx = summary["max_x"]
    err_console.print(f"maximum at ({mx[0]:.3f}, {mx[1]:.3f}, {mx[2]:.3f}) m, {where}", highlight=False)
    if "section" in summary:
        sec = summary["section"]
        above = sec["height_above_face_mm"]
        err_console.print(
            f"section y = {sec['y']:.3f} m: maximum at z = {sec['max_x'][2]:.3f} m, "
            + ("over no top face" if above is None else f"{above:+.1f} mm from the top face under it"),
            highlight=False,
        )
        typer.echo(sec["png"])
    typer.echo(summary["png"])  # the last line on stdout is the main figure


@handle_errors
def ensemble(
    model: list[Path] = typer.Option(
        ...,
        "--model",
        metavar="RUN",
        help="A `graspnerf transfer` run; repeat it (at least 2): the ensemble's members, in order.",
    ),
    out: Path | None = typer.Option(None, "--out", help="Run folder. Default: runs/grasp/ensemble--<runs>."),
    force: bool = options.force("Rewrite the run even if an identical one exists."),
    json_out: bool = options.json("Print the result as JSON on stdout."),
) -> None:
    """Make one grasp model of several transfer runs: Θ is the mean of theirs (e.g. one preset, other seeds).

    Nothing is trained or copied: the run names its members by path and fingerprint.

    Every later stage (optimize, evaluate, declutter, heatmap) takes it as --model.
    """
    from ..grasping.ensemble import EnsembleRequest, make_ensemble

    result = make_ensemble(EnsembleRequest(list(model), out=out, force=force))
    report_run(
        result,
        json_out,
        "this ensemble",
        lambda: f"[green]made[/] {result.run}: the mean Θ of {len(model)} grasp models",
    )


def register(app: typer.Typer) -> None:
    app.command("transfer")(transfer)
    app.command("ensemble")(ensemble)
    app.command("heatmap")(heatmap)
