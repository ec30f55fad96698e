"""`graspnerf pretrain` and `graspnerf render`: options -> graspnerf_cli.training."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer

from ..common.cli_support import err_console, handle_errors, print_json
from . import options

PresetChoice = options.preset_choice("pretrain")


class DeviceChoice(str, Enum):
    auto = "auto"
    cpu = "cpu"
    cuda = "cuda"


class AmpChoice(str, Enum):
    none = "none"
    bf16 = "bf16"


@handle_errors
def pretrain(
    data: list[str] = typer.Option(..., "--data", help="Training dataset REF (repeatable): name@vK, name or a folder."),
    val_data: list[str] = typer.Option(
        [], "--val-data", help="Held-out dataset REF (repeatable). Default: hold out the last episodes of --data."
    ),
    preset: PresetChoice = options.preset(PresetChoice, options.preset_help("pretrain")),  # type: ignore[valid-type]
    config: Path | None = options.config(),
    override: list[str] = options.override(),
    out: Path | None = typer.Option(None, "--out", help="Run folder. Default: runs/nerf/<datasets>--<preset>."),
    resume: bool = options.resume("Continue from the run's last checkpoint."),
    force: bool = options.force(),
    vit_weights: Path | None = typer.Option(None, "--vit-weights", help="Local ViT .safetensors/.pth (timm path)."),
    vit_pretrained: bool = typer.Option(False, "--vit-pretrained", help="Download ViT weights from the timm hub."),
    device: DeviceChoice = options.device(DeviceChoice.auto, "auto, cpu or cuda."),
    steps: int | None = typer.Option(None, "--steps", min=1, help="Override: optimiser steps."),
    rays: int | None = typer.Option(None, "--rays", min=1, help="Override: rays per step."),
    lr_omega: float | None = typer.Option(None, "--lr-omega", help="Override: Adam learning rate of Ω."),
    lr_phi: float | None = typer.Option(None, "--lr-phi", help="Override: Adam learning rate of Φ."),
    warmup: int | None = typer.Option(None, "--warmup", min=0, help="Override: warm-up steps."),
    precision: options.PrecisionChoice | None = options.precision(),
    amp: AmpChoice | None = typer.Option(None, "--amp", help="Deprecated: --amp bf16 = --precision bf16.", hidden=True),
    seed: int | None = typer.Option(None, "--seed", min=0, help="Override: seed."),
    depth_weight: float | None = typer.Option(
        None,
        "--depth-weight",
        help="Weight W of an L1 depth loss (m) on the colour loss's rays, against the shards' depth "
        "(simulation only; inference still takes RGB). 0 = the paper.",
    ),
    json_out: bool = options.json("Print the final summary as JSON on stdout."),
) -> None:
    """Train the VisionNeRF (Ω encoder + Φ MLP) for novel-view synthesis on the three cameras.

    An identical finished run (same inputs, config and code version) is reused; --force redoes it."""
    from ..training.pretrain import PretrainRequest
    from ..training.pretrain import pretrain as run_pretrain

    flags = {
        "steps": steps,
        "rays_per_step": rays,
        "lr_omega": lr_omega,
        "lr_phi": lr_phi,
        "warmup_steps": warmup,
        "precision": precision.value if precision else ({"bf16": "bf16", "none": "fp32"}[amp.value] if amp else None),
        "seed": seed,
        "depth_weight": depth_weight,
    }
    cfg = options.stage_config("pretrain", preset, config, override, **flags)
    req = PretrainRequest(
        data=list(data),
        config=cfg,
        out=out,
        val_data=list(val_data),
        resume=resume,
        force=force,
        vit_weights=vit_weights,
        vit_pretrained=vit_pretrained,
        device=device.value,
        plain=True if json_out else None,
        preset_name=preset.value,
    )
    result = run_pretrain(req)
    if not result.main_process:
        return
    if result.skipped:
        err_console.print(f"{result.run} already holds an identical finished run; skipping (pass --force to redo it)")
    m = result.manifest.metrics
    if json_out:
        print_json(result.doc)
    else:
        held = f"{m.heldout_psnr:.2f} dB" if m.heldout_psnr is not None else "n/a"
        base = f"{m.baseline_psnr:.2f} dB" if m.baseline_psnr is not None else "n/a"
        depth = ""
        if m.heldout_depth_mae_mm is not None:
            obj = f"{m.heldout_object_depth_mae_mm:.1f}" if m.heldout_object_depth_mae_mm is not None else "n/a"
            depth = f"; held-out depth MAE {m.heldout_depth_mae_mm:.1f} mm (objects {obj} mm)"
        err_console.print(
            f"held-out PSNR {held}, mean-image baseline {base}, train PSNR {m.train_psnr:.2f} dB{depth}",
            highlight=False,
        )
        typer.echo(str(result.run))


@handle_errors
def render(
    model: Path = typer.Option(..., "--model", help="A backbone run folder written by `graspnerf pretrain`."),
    data: str = typer.Option(..., "--data", help="Dataset REF to take the scene from."),
    scene: int = typer.Option(..., "--scene", min=0, help="Scene index in the dataset."),
    png: Path | None = typer.Option(None, "--png", help="Write the ground truth vs render grid here."),
    device: DeviceChoice = options.device(DeviceChoice.cpu, "auto, cpu or cuda."),
    json_out: bool = options.json("Print the PSNRs as JSON on stdout."),
) -> None:
    """From each camera as the source, render the other two views; print the PSNR of each pair."""
    from ..inference.render_views import render_scene

    out = render_scene(model, data, scene, png, device.value)
    if json_out:
        print_json(out)
        return
    for p in out["pairs"]:
        typer.echo(f"{p['source']:>5} -> {p['target']:<5} PSNR {p['psnr']:.2f} dB")
    typer.echo(f"mean PSNR {out['mean_psnr']:.2f} dB")
    if png:
        typer.echo(out["png"])  # the last line on stdout is the file written


def register(app: typer.Typer) -> None:
    app.command("pretrain")(pretrain)
    app.command("render")(render)
