"""Every named preset of every stage, in one registry (after nerfstudio's ``method_configs``).

``PRESETS[stage][name]`` is a `Preset`: a base preset of the stage's own config module (``smoke``,
``cpu``, ``paper``: `training/presets.py`, `training/transfer_config.py`, `grasping/config.py`,
`baselines/pick_config.py` hold their values) plus the fields a derived preset sets over it. The
quickstart's ``quick`` presets live here (they were JSON and flags written by
`pipelines/quickstart.sh`). ``--preset NAME`` of a stage command takes any name registered for its
stage; `build` gives the complete, validated config, and tests/test_presets.py builds every one.

A derived preset's config records its base in ``preset`` (``quick`` pretrains from ``smoke`` with
more steps), so a run made with ``--preset quick`` is the run the quickstart made before, to the byte.

Stages: ``pretrain`` (PretrainConfig), ``transfer`` (TransferConfig), ``optimize`` (OptimizeConfig,
for optimize, evaluate and declutter), ``train-baseline`` (PickConfig).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .common.errors import UsageError

STAGES = ("pretrain", "transfer", "optimize", "train-baseline")
BASE_PRESETS = ("smoke", "cpu", "paper")


@dataclass(frozen=True)
class Preset:
    """A named, complete config of one stage: the base preset and the fields set over it."""

    stage: str
    name: str
    description: str
    base: str
    values: dict[str, Any] = field(default_factory=dict)

    def build(self, *, config_file: Path | None = None, overrides: list[str] | None = None, **flags: Any) -> Any:
        """The stage's config: base preset < these values < ``config_file`` < ``overrides`` < ``flags``."""
        return _BUILDERS[self.stage](self, config_file, overrides, flags)


def _pretrain(p: Preset, config_file, overrides, flags):
    from .training.presets import resolve_config

    return resolve_config(p.base, config_file, flags, items=overrides, base=p.values)


def _transfer(p: Preset, config_file, overrides, flags):
    from .training.transfer_config import resolve_transfer_config

    if flags:
        overrides = [*(overrides or []), *(f"{k}={_json(v)}" for k, v in flags.items() if v is not None)]
    return resolve_transfer_config(p.base, overrides, config_file=config_file, base=p.values)


def _optimize(p: Preset, config_file, overrides, flags):
    from .grasping.config import resolve_optimize_config

    return resolve_optimize_config(p.base, config_file=config_file, overrides=overrides, base=p.values, **flags)


def _pick(p: Preset, config_file, overrides, flags):
    from .baselines.pick_config import resolve_pick_config

    if flags:
        overrides = [*(overrides or []), *(f"{k}={_json(v)}" for k, v in flags.items() if v is not None)]
    return resolve_pick_config(p.base, overrides, config_file=config_file, base=p.values)


def _json(value: Any) -> str:
    import json

    return json.dumps(value)


_BUILDERS = {"pretrain": _pretrain, "transfer": _transfer, "optimize": _optimize, "train-baseline": _pick}

_BASE_TEXT = {
    "smoke": "seconds: proves the wiring (tests, CI), not the learning",
    "cpu": "the default: the whole matrix on a 2-core CPU in hours",
    "paper": "the paper's sizes and schedules (a GPU)",
}


def _bases(stage: str) -> dict[str, Preset]:
    return {n: Preset(stage, n, _BASE_TEXT[n], n) for n in BASE_PRESETS}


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
        **_bases("pretrain"),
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
        **_bases("transfer"),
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
        **_bases("optimize"),
        "quick": Preset(
            "optimize",
            "quick",
            "the quickstart's evaluation: the cpu preset with 4096 candidates",
            "cpu",
            {"candidates": 4096},
        ),
    },
    "train-baseline": _bases("train-baseline"),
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


def build_config(stage: str, name: str, **kwargs: Any) -> Any:
    """``get_preset(stage, name).build(**kwargs)``."""
    return get_preset(stage, name).build(**kwargs)


def _stage(stage: str) -> dict[str, Preset]:
    if stage not in PRESETS:
        raise UsageError(f"unknown stage '{stage}'", hint=f"use one of {', '.join(PRESETS)}")
    return PRESETS[stage]
