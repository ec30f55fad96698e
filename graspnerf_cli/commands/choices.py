"""Option choices shared by several commands."""

from __future__ import annotations

from enum import Enum


class PrecisionChoice(str, Enum):
    auto = "auto"
    fp32 = "fp32"
    bf16 = "bf16"


PRECISION_HELP = "auto: bf16 where the hardware runs it natively (CUDA bf16, CPU AMX/AVX512-BF16), else fp32."


def preset_choice(stage: str) -> type[Enum]:
    """The ``--preset`` choices of ``stage``: every name in the preset registry (graspnerf_cli/presets.py)."""
    from ..presets import preset_names

    names = preset_names(stage)
    return Enum(f"{stage.title().replace('-', '')}Preset", {n.replace("-", "_"): n for n in names}, type=str)  # type: ignore[return-value]


def preset_help(stage: str) -> str:
    from ..presets import PRESETS

    return "; ".join(f"{p.name}: {p.description}" for p in PRESETS[stage].values()) + "."


def config_options() -> tuple[object, object]:
    """The ``--config FILE`` and ``--override KEY=VALUE`` options every stage command takes."""
    import typer

    from ..common.overrides import CONFIG_HELP, OVERRIDE_FLAG, OVERRIDE_HELP

    return (
        typer.Option(None, "--config", help=CONFIG_HELP),
        typer.Option([], OVERRIDE_FLAG, help=OVERRIDE_HELP),
    )


MODEL_HELP = (
    "Grasp model: a run folder (transfer, ensemble or train-baseline), or a shipped model's name "
    "(general; `graspnerf models list`). Default: the shipped general model."
)


def model_option():
    """``--model``, optional: without it a command uses the shipped general model (`models.resolve_model`)."""
    import typer

    return typer.Option(None, "--model", help=MODEL_HELP)
