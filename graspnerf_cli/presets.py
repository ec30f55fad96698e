"""Every preset of every stage, complete, in one registry (after nerfstudio's ``method_configs``).

``PRESETS[stage][name]`` is a `Preset`: the base presets ``smoke``, ``cpu`` and ``paper`` hold every value
they set (the tables below, a column each), and a derived preset names its base and the fields it sets
over it. The config classes are the schema and stay in their modules (``pretrain``: PretrainConfig,
``transfer``: TransferConfig, ``optimize``: OptimizeConfig, for optimize, evaluate and declutter,
``train-baseline``: PickConfig); the VisionNeRF's shapes of the base presets are
`training/model_sizes.py`'s, which the transfer trainer reads too.

`resolve` gives any preset's complete, validated config, the one layering for every stage: base preset <
the preset's values < ``--config`` file < ``--override`` items < the command's flags. ``--preset NAME``
of a stage command takes any name registered for its stage, and tests/test_presets.py resolves every one.

A derived preset's config records its base in ``preset`` (``quick`` pretrains from ``smoke`` with
more steps), so a run made with ``--preset quick`` is the run the quickstart made before, to the byte.
The quickstart's ``quick`` presets were JSON and flags written by `pipelines/quickstart.sh`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from .common.errors import UsageError
from .common.overrides import FIX_HINT, layered, validate_config
from .training.model_sizes import MODEL_SIZES

STAGES = ("pretrain", "transfer", "optimize", "train-baseline")
BASE_PRESETS = ("smoke", "cpu", "paper")


@dataclass(frozen=True)
class Preset:
    """A named, complete config of one stage: its base preset and the fields it sets over it (a base
    preset: every field it sets)."""

    stage: str
    name: str
    description: str
    base: str
    values: dict[str, Any] = field(default_factory=dict)


def _columns(table: dict[str, tuple[Any, ...]]) -> dict[str, dict[str, Any]]:
    """A base-preset table, a row per (dotted) field and a column per base preset, as each preset's
    values; ``...`` leaves the field at the config's default."""
    out: dict[str, dict[str, Any]] = {name: {} for name in BASE_PRESETS}
    for key, row in table.items():
        *groups, leaf = key.split(".")
        for name, value in zip(BASE_PRESETS, row, strict=True):
            if value is not ...:
                node = out[name]
                for group in groups:
                    node = node.setdefault(group, {})
                node[leaf] = value
    return out


_BASE_TEXT = {
    "smoke": "seconds: proves the wiring (tests, CI), not the learning",
    "cpu": "the default: the whole matrix on a 2-core CPU in hours",
    "paper": "the paper's sizes and schedules (a GPU)",
}

# Pretraining. cpu: a 2-core CPU (its wall time: docs/MODEL.md). paper: 8000 epochs of 500 scenes at batch size 1.
_PRETRAIN = _columns(
    {
        #                    smoke  cpu     paper
        "render.n_coarse": (8, 24, 64),
        "render.n_fine": (8, 24, 64),
        "steps": (6, 2500, 8000 * 500),
        "rays_per_step": (64, 256, 1024),
        "lr_omega": (..., 1e-4, 1e-4),
        # Φ gets a NeRF-typical 5e-4 on a CPU: 1e-5 barely moves Φ in 2500 steps
        "lr_phi": (..., 5e-4, 1e-5),
        # the paper's 10 000-step warm-up is longer than the whole CPU run
        "warmup_steps": (2, 100, 10000),
        # a short run ends on a cosine decay: at a constant rate the held-out PSNR swung by 1.5 dB between evaluations
        "lr_decay": (..., "cosine", ...),
        "val_scenes": (5, 50, 50),
        "eval_scenes": (2, 20, 50),
        "eval_pixels": (64, 256, 2048),
        "eval_every": (3, 1250, 20000),
        "checkpoint_every": (2, 250, 5000),
        "log_every": (1, ..., 100),
    }
)
_PRETRAIN = {name: {"model": MODEL_SIZES[name], **values} for name, values in _PRETRAIN.items()}

# Transfer. Ψ's width is not given by the paper; unset = Φ's width. A narrower Ψ makes the frozen step
# (Φ forward + Ψ forward/backward) cheaper on a CPU. Timings: docs/RESULTS.md, not here.
_TRANSFER = _columns(
    {
        #                            smoke  cpu          paper
        "epochs": (2, 12, 250),  # cpu: 12 epochs of 100 scenes, 1200 frozen steps
        "obs_per_step": (3, 3, 3),
        "eval_every_epochs": (1, 4, 10),
        "checkpoint_every_steps": (2, 200, 1000),
        "head.width": (16, 128, ...),
        "feature_cache_dtype": (..., "bfloat16", ...),
    }
)

# Evaluation. paper: the paper's numbers. cpu: 2^11 candidates with successive halving after steps 2, 4, 6
# and 8: a third of the Θ evaluations of 2^11 without it, at the same errors (docs/RESULTS.md), then the
# polish: a ±4 mm line search along d through the best five (1.5 % more evaluations; lower summed error on
# both validation sets and on the test scenes for the general and the set-B models). Halving and polish are
# gradient ascent's (OptimizeConfig's ``gradient_ascent`` group): the other methods take the rest.
_OPTIMIZE = _columns(
    {
        #                             smoke  cpu           paper
        "candidates": (256, 2048, ...),
        "chunk": (256, ..., ...),
        "gradient_ascent.halving": (..., (2, 4, 6, 8), ...),
        "gradient_ascent.polish_mm": (..., 4.0, ...),
    }
)

# The Transporter's pick network. cpu: 1000 steps of 2 heightmaps at 128x128 (its wall time: docs/RESULTS.md).
# paper: Ravens trains its attention stream (ResNet43-8s: down to 1/8, 64..512 channels) with Adam 1e-4;
# here 1/8 resolution, 64..512 channels, 2 blocks per level, 15 M parameters.
_PICK = _columns(
    {
        #                       smoke  cpu  paper
        "width": (8, ..., 64),
        "levels": (2, ..., 3),
        "blocks": (..., ..., 2),
        "steps": (3, ..., 20000),
        "batch": (2, ..., 8),
        "lr": (..., ..., 1e-4),
        "checkpoint_every": (2, ..., 1000),
    }
)


def _bases(stage: str, values: dict[str, dict[str, Any]]) -> dict[str, Preset]:
    return {n: Preset(stage, n, _BASE_TEXT[n], n, values[n]) for n in BASE_PRESETS}


# `cpu-fused` over the cpu transfer preset; `cpu-general` is the same Θ trained for fewer epochs of a larger set.
_CPU_FUSED: dict[str, Any] = {
    "epochs": 30,
    "eval_every_epochs": 30,
    "joint_model": {
        "vit_name": "none",
        "local_layers": 4,
        "mlp_width": 64,
        "mlp_blocks": 2,
        "conditioning": "fused",
    },
    "head": {"width": 64},
    "candidates": 1024,
    "near_negatives": 256,
    # chosen over three seeds on two validation sets: docs/RESULTS.md
    "mined_negatives": 128,
    "lr": 1e-3,
}


# The fused Θ's Ω and Φ, as a VisionNeRF to pretrain: exactly cpu-fused's joint_model over the cpu model.
_FUSED_MODEL: dict[str, Any] = dict(_CPU_FUSED["joint_model"])


PRESETS: dict[str, dict[str, Preset]] = {
    "pretrain": {
        **_bases("pretrain", _PRETRAIN),
        "cpu-fused": Preset(
            "pretrain",
            "cpu-fused",
            "the cpu-fused Θ's Ω (ViT-free CNN) and fused Φ, trained by rendering leave-one-view-out: each step "
            "conditions on the two other cameras and renders the third; half the rays on objects; then "
            "`transfer --backbone RUN --preset cpu-fused`",
            "cpu",
            {
                "model": _FUSED_MODEL,
                "steps": 4000,
                "rays_per_step": 512,
                "object_ray_fraction": 0.5,
                "lr_omega": 1e-3,
                "lr_phi": 1e-3,
                "warmup_steps": 200,
                "eval_every": 2000,
                "checkpoint_every": 500,
            },
        ),
        "quick": Preset(
            "pretrain",
            "quick",
            "the quickstart: the smoke-sized network trained for 1500 steps, held-out PSNR at the end",
            "smoke",
            {
                "steps": 1500,
                "rays_per_step": 256,
                "eval_every": 1000,
                "eval_scenes": 4,
                "val_scenes": 4,
                "checkpoint_every": 100,
                "log_every": 10,
            },
        ),
    },
    "transfer": {
        **_bases("transfer", _TRANSFER),
        "quick": Preset(
            "transfer",
            "quick",
            "the quickstart's frozen-backbone head: smoke sizes, 40 epochs",
            "smoke",
            {"epochs": 40, "eval_every_epochs": 40},
        ),
        "cpu-fused": Preset(
            "transfer",
            "cpu-fused",
            "the best Θ measured on a 2-core CPU (--backbone none): ViT-free CNN Ω, Φ conditioned on all "
            "views at once (mean and variance over views), near-surface and mined negatives, 3000 steps",
            "cpu",
            _CPU_FUSED,
        ),
        "cpu-general": Preset(
            "transfer",
            "cpu-general",
            "a member of the general model: cpu-fused for 10 epochs of set R (gen-scenes --set R --episodes 60 "
            "--split train --seed 2, default and --colors rgb-grey); pipelines/general.sh trains five seeds "
            "and four more with --override epochs=20 on each and averages all 18 (graspnerf ensemble)",
            "cpu",
            # measured over 18 seeds and their ensembles on three scene sets: docs/RESULTS.md
            {**_CPU_FUSED, "epochs": 10, "eval_every_epochs": 10},
        ),
        "quick-nonerf": Preset(
            "transfer",
            "quick-nonerf",
            "the quickstart's no-NeRF model (--backbone none): the ViT-free CNN Θ with near-surface negatives",
            "smoke",
            {
                "epochs": 12,
                "eval_every_epochs": 12,
                "joint_model": {
                    "vit_name": "none",
                    "local_dim": 32,
                    "local_layers": 4,
                    "mlp_width": 128,
                    "mlp_blocks": 3,
                },
                "head": {"width": 128},
                "candidates": 1024,
                "near_negatives": 256,
            },
        ),
    },
    "optimize": {
        **_bases("optimize", _OPTIMIZE),
        "quick": Preset(
            "optimize",
            "quick",
            "the quickstart's evaluation: the cpu preset with 4096 candidates",
            "cpu",
            {"candidates": 4096},
        ),
    },
    "train-baseline": _bases("train-baseline", _PICK),
}


def preset_names(stage: str) -> list[str]:
    """The names ``--preset`` takes for ``stage``, base presets first."""
    return list(_stage(stage))


def get_preset(stage: str, name: str) -> Preset:
    """The preset ``name`` of ``stage``; an unknown one is a UsageError that lists the known ones."""
    presets = _stage(stage)
    if name not in presets:
        raise UsageError(f"unknown {stage} preset '{name}'", hint=f"use one of {', '.join(presets)}")
    return presets[name]


class _Words(NamedTuple):
    what: str  # a config's name in its error messages
    example: str  # the --override example of a malformed item's hint
    records_preset: bool  # the config has a ``preset`` field: the base it started from


_WORDS = {
    "pretrain": _Words("pretrain", "steps=100", True),
    "transfer": _Words("transfer", "epochs=10", True),
    "optimize": _Words("optimize", "top_k=10", False),
    "train-baseline": _Words("pick", "steps=100", True),
}


def resolve(
    stage: str, preset: str, config_file: Path | None = None, overrides: list[str] | None = None, **flags: Any
) -> Any:
    """The complete config of ``stage``'s ``preset``: the base preset < the preset's values < ``config_file``
    < ``overrides`` (``key=value`` items) < ``flags`` (fields by dotted name, e.g. ``model.mlp_width``, from
    a command's own options; None: not given). A bad preset, key or value is a UsageError (exit 2)."""
    p = get_preset(stage, preset)
    words = _WORDS[stage]
    layers = [{"preset": p.base}] if words.records_preset else []
    layers += [PRESETS[stage][p.base].values] + ([p.values] if p.name != p.base else [])
    data = layered(
        layers, config_file=config_file, overrides=overrides, flags=flags, what=words.what, example=words.example
    )
    return _validate(stage, data)


def _validate(stage: str, data: dict[str, Any]) -> Any:
    """``data`` as ``stage``'s config class (imported here: the config modules load torch). optimize's
    errors name the command's flags (`make_config`), the others' the config field."""
    if stage == "optimize":
        from .grasping.search.config import make_config

        return make_config(**data)
    if stage == "pretrain":
        from .training.presets import PretrainConfig as schema
    elif stage == "transfer":
        from .training.transfer_config import TransferConfig as schema
    else:
        from .baselines.pick_config import PickConfig as schema
    return validate_config(schema, data, _WORDS[stage].what, FIX_HINT)


def _stage(stage: str) -> dict[str, Preset]:
    if stage not in PRESETS:
        raise UsageError(f"unknown stage '{stage}'", hint=f"use one of {', '.join(PRESETS)}")
    return PRESETS[stage]
