"""Every option that several commands take, declared once; and the optimiser's option group.

Each shared option is a factory returning ``typer.Option``: the flag name, its default and its
type live here, and a command may pass its own help sentence (what ``--force`` redoes differs from
command to command). Factories keep Typer's plain function signatures, which is all the CLI uses;
options generated from the pydantic configs (tyro's way) would replace the hand-written help
sentences and the flags that are not config fields (``--device``, ``--json``, ``--force``), which
is most of what a command declares.

`optimiser_options` puts the optimiser's options (``--candidates``, ``--steps``, ``--halving``,
``--polish-mm``, ``--precision``, ``--preset``, ``--config``, ...) into the commands that run the
optimiser (optimize, evaluate, declutter) from one table, `OPTIMISER`.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Sequence
from enum import Enum
from pathlib import Path
from typing import Any

import typer


class PrecisionChoice(str, Enum):
    auto = "auto"
    fp32 = "fp32"
    bf16 = "bf16"


PRECISION_HELP = "auto: bf16 where the hardware runs it natively (CUDA bf16, CPU AMX/AVX512-BF16), else fp32."
DEVICE_HELP = "auto, cpu, cuda, cuda:N."
MODEL_HELP = (
    "Grasp model: a run folder (transfer, ensemble or train-baseline), or a shipped model's name "
    "(general; `graspnerf models list`). Default: the shipped general model."
)


def preset_choice(stage: str) -> type[Enum]:
    """The ``--preset`` choices of ``stage``: every name in the preset registry (graspnerf_cli/presets.py)."""
    from ..presets import preset_names

    names = preset_names(stage)
    return Enum(f"{stage.title().replace('-', '')}Preset", {n.replace("-", "_"): n for n in names}, type=str)  # type: ignore[return-value]


def preset_help(stage: str) -> str:
    from ..presets import PRESETS

    return "; ".join(f"{p.name}: {p.description}" for p in PRESETS[stage].values()) + "."


def preset(choice: type[Enum], help: str) -> Any:
    """``--preset NAME`` over ``choice`` (a `preset_choice`), default ``cpu``."""
    return typer.Option(choice("cpu"), "--preset", help=help)


def config() -> Any:
    """``--config FILE``: a stage's config file, below --override and the flags."""
    from ..common.overrides import CONFIG_HELP

    return typer.Option(None, "--config", help=CONFIG_HELP)


def override() -> Any:
    """``--override KEY=VALUE`` (repeatable)."""
    from ..common.overrides import OVERRIDE_FLAG, OVERRIDE_HELP

    return typer.Option([], OVERRIDE_FLAG, help=OVERRIDE_HELP)


def deprecated_set() -> Any:
    """``--set KEY=VALUE`` of transfer and train-baseline: the old spelling of --override."""
    return typer.Option([], "--set", help="Deprecated: --override (the same KEY=VALUE).")


def stage_config(
    stage: str, preset: Enum, config: Path | None, override: list[str], set_: Sequence[str] = (), **flags: Any
) -> Any:
    """The config a stage command runs: its --preset < --config < the deprecated --set items (with
    one warning) < --override < ``flags`` (the command's own options; None: not given)."""
    from ..common.cli_support import err_console
    from ..common.overrides import deprecated_set
    from ..presets import resolve

    items = [*deprecated_set(set_, lambda m: err_console.print(m, highlight=False)), *override]
    return resolve(stage, preset.value, config_file=config, overrides=items, **flags)


def precision(help: str = PRECISION_HELP) -> Any:
    """``--precision auto|fp32|bf16``; unset (None): the preset's."""
    return typer.Option(None, "--precision", help=help)


def device(default: str | Enum = "auto", help: str = DEVICE_HELP) -> Any:
    """``--device``: a str (``cuda:N`` allowed) or, where a command takes fewer, a choice enum's member."""
    return typer.Option(default, "--device", help=help)


def json(help: str) -> Any:
    """``--json``: the command's result as one JSON document on stdout (parameter ``json_out``)."""
    return typer.Option(False, "--json", help=help)


def force(help: str = "Redo the run even if an identical one exists.") -> Any:
    return typer.Option(False, "--force", help=help)


def resume(help: str = "Continue an unfinished run from its last checkpoint.") -> Any:
    return typer.Option(False, "--resume", help=help)


def model(help: str = MODEL_HELP) -> Any:
    """``--model``, optional: without it a command uses the shipped general model (`models.resolve_model`)."""
    return typer.Option(None, "--model", help=help)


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
VIEWS_HELP = "Objective: 1 = Θ(g, o_1); 3 = Σ_i Θ(g, o_i) (default)."


@functools.cache
def _optimiser_table() -> dict[str, tuple[Any, Callable[[str], Any], str]]:
    """name -> (annotation, option factory taking the help sentence, default help sentence)."""
    opt_preset = preset_choice("optimize")

    def flag(name: str) -> Callable[[str], Any]:
        return lambda help: typer.Option(None, name, help=help)

    return {
        "views": (int | None, flag("--views"), VIEWS_HELP),
        "candidates": (int | None, flag("--candidates"), "Initial candidates (paper: 8192)."),
        "steps": (int | None, flag("--steps"), "Optimisation steps (paper: 16)."),
        "record": (str | None, flag("--record"), "Recorded steps (paper: 8,12,16)."),
        "lr": (float | None, flag("--lr"), "Adam learning rate at step 0 (paper: 0.05)."),
        "decay": (float | None, flag("--decay"), "Learning-rate factor per step (paper: 0.8)."),
        "seed": (int | None, flag("--seed"), "Seed of the initial candidates."),
        "halving": (str | None, flag("--halving"), HALVING_HELP),
        "nms_mm": (float | None, flag("--nms-mm"), "Top five at least this many mm apart (0: paper)."),
        "polish_mm": (float | None, flag("--polish-mm"), POLISH_HELP),
        "precision": (PrecisionChoice | None, precision, PRECISION_HELP + " Default: auto."),
        "preset": (opt_preset, lambda help: preset(opt_preset, help), OPT_PRESET_HELP),
        "config": (Path | None, lambda help: config(), ""),
        "override": (list[str], lambda help: override(), ""),
    }


OPTIMISER = tuple(_optimiser_table())
"""The optimiser's options, in the order a command's help lists them."""


def optimiser_options(*names: str, help: dict[str, str] | None = None, into: str = "opt") -> Callable:
    """Replace a command's parameter ``into`` by the optimiser options ``names`` (default: all of
    `OPTIMISER`), in `OPTIMISER`'s order, and hand the command their values as one dict ``into``.

    ``help`` gives a command its own sentence for an option (``{"seed": "..."}``)."""
    table = _optimiser_table()
    chosen = [n for n in OPTIMISER if n in (names or OPTIMISER)]
    unknown = set(names) - set(table) | set(help or {}) - set(chosen)
    if unknown:
        raise ValueError(f"not an optimiser option of this command: {', '.join(sorted(unknown))}")

    def decorate(func: Callable) -> Callable:
        sig = inspect.signature(func)
        if into not in sig.parameters:
            raise TypeError(f"{func.__name__} has no parameter {into!r} for the optimiser options")
        params: list[inspect.Parameter] = []
        annotations = {k: v for k, v in func.__annotations__.items() if k != into}
        for p in sig.parameters.values():
            if p.name != into:
                params.append(p)
                continue
            for n in chosen:
                annotation, factory, default_help = table[n]
                default = factory((help or {}).get(n, default_help))
                params.append(
                    inspect.Parameter(n, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=annotation)
                )
                annotations[n] = annotation

        @functools.wraps(func)
        def command(**kwargs: Any) -> Any:
            kwargs[into] = {n: kwargs.pop(n) for n in chosen}
            return func(**kwargs)

        command.__signature__ = sig.replace(  # type: ignore[attr-defined]
            parameters=[p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in params]
        )
        command.__annotations__ = annotations
        return command

    return decorate


def optimiser_flags(opt: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """The OptimizeConfig fields that the options in ``opt`` (and ``extra``) set: enums to their
    values, ``--views`` checked, ``--record`` and ``--halving`` ('off': none) read as steps; --preset,
    --config and --override are not fields and stay out."""
    from ..common.errors import UsageError
    from ..grasping.search.config import parse_steps

    views = opt.get("views")
    if views is not None and views not in (1, 3):
        raise UsageError(f"--views {views} is not 1 or 3", hint="1: Θ(g, o_1); 3: Σ_i Θ(g, o_i)")
    flags = {k: v for k, v in {**opt, **extra}.items() if k not in ("preset", "config", "override")}
    if isinstance(flags.get("record"), str):
        flags["record"] = parse_steps(flags["record"])
    halving = flags.get("halving")
    if isinstance(halving, str):
        off = halving.strip().lower() in ("off", "none", "")
        flags["halving"] = () if off else parse_steps(halving, "--halving", "2,4,6,8")
    return {k: v.value if isinstance(v, Enum) else v for k, v in flags.items()}


def optimize_config(opt: dict[str, Any], **extra: Any) -> Any:
    """The OptimizeConfig of the options ``opt`` of `optimiser_options`: the --preset (any optimize
    preset of the registry) < --config < --override < the flags."""
    return stage_config("optimize", opt["preset"], opt["config"], opt["override"], **optimiser_flags(opt, **extra))


def base_preset(preset: str) -> str:
    """The base preset an optimize registry preset starts from: what evaluate and declutter record."""
    from ..presets import get_preset

    return get_preset("optimize", preset).base
