"""TransferConfig: how the grasp-success head Ψ is trained (paper section 3.1, "Training").

Presets (their values: graspnerf_cli/presets.py): ``smoke`` proves the wiring in seconds; ``cpu``
(default) trains on a 2-core CPU in minutes to an hour; ``paper`` is the paper's schedule (250
epochs). Every field can be overridden with ``--override key=value``; the resolved config is stored
in the run's manifest.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..common.atomic import fingerprint as json_fingerprint
from ..common.errors import UsageError, ValidationError
from ..model.config import GraspHeadConfig, ModelConfig
from .model_sizes import MODEL_SIZES

if TYPE_CHECKING:
    from ..model.vit_init import VitInit

PresetName = Literal["smoke", "cpu", "paper"]


# Fields added after runs were made with the config: omitted from a run's fingerprint while they hold
# their defaults (which reproduce the runs made before them), so those runs are still found identical.
FINGERPRINT_NEUTRAL = (
    "beside_negatives",
    "beside_distance",
    "beside_above",
    "positive_margin",
    "lr_schedule",
    "mined_negatives",
    "mined_steps",
    "mined_lr",
    "mined_margin",
    "backbone_training",
    "backbone_lr_factor",
    "train_episodes",
    "hole_negatives",
    "hole_above",
)


class TransferConfig(BaseModel):
    """Everything that decides a transfer run's result (it is part of the run's fingerprint)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    preset: PresetName = "cpu"
    candidates: int = Field(2048, ge=2, le=1 << 20, description="candidates per observation: 1 positive + negatives")
    lr: float = Field(1e-4, gt=0, description="Adam learning rate (Ψ; and Ω, Φ with --backbone none)")
    lr_schedule: Literal["constant", "cosine"] = Field(
        "constant", description="constant: lr throughout (the paper); cosine: lr * (1 + cos(pi * step / steps)) / 2"
    )
    epochs: int = Field(40, ge=1, le=1_000_000, description="passes over all training observations (3 per scene)")
    obs_per_step: int = Field(3, ge=1, le=1 << 16, description="observations per optimiser step (the batch)")
    head: GraspHeadConfig = Field(default_factory=GraspHeadConfig)
    heldout_fraction: float = Field(
        0.1, ge=0, lt=1, description="share of episodes held out for the test metric when no --val-data"
    )
    heldout_max_scenes: int = Field(50, ge=1, description="held-out scenes evaluated at most")
    eval_every_epochs: int = Field(5, ge=1, description="held-out metric every this many epochs (and at the end)")
    checkpoint_every_steps: int = Field(200, ge=1, description="checkpoint every this many steps (and at the end)")
    feature_cache_dtype: Literal["float32", "bfloat16"] = Field(
        "float32", description="dtype of the cached frozen-encoder features"
    )
    near_negatives: int = Field(
        0,
        ge=0,
        description="training negatives placed near top faces along d, above or below them (0: the paper)",
    )
    near_distance: tuple[float, float] = Field(
        (0.002, 0.02), description="metres along d from a top face, [min, max], of the near negatives"
    )
    near_other: float = Field(
        0.5, ge=0, le=1, description="share of the near negatives placed around the other objects' top faces"
    )
    beside_negatives: int = Field(
        0,
        ge=0,
        description="training negatives beside top faces: sideways of a face, below its height, outside every "
        "face seen from above (a U's notch, a block's side); 0: none",
    )
    beside_distance: tuple[float, float] = Field(
        (0.003, 0.03), description="metres sideways from a face point, [min, max], of the beside negatives"
    )
    beside_above: float = Field(
        0.0,
        ge=0,
        le=0.2,
        description="metres above its face that a beside negative's height may reach (the air over a hole or "
        "a notch); 0: from the floor to the face",
    )
    hole_negatives: int = Field(
        0,
        ge=0,
        description="training negatives over the demonstrated object's holes and notches: in the x-y bounding box "
        "of its face, on no face seen from above, from the floor to hole_above over the face (the air over a "
        "ring's hole, where Θ's maximum otherwise floats above the ring); 0: none",
    )
    hole_above: float = Field(
        0.04, gt=0, le=0.2, description="metres above the face that a hole negative's height may reach"
    )
    positive_margin: float = Field(
        0.0,
        ge=0,
        le=0.05,
        description="metres: the positive is uniform over the demonstrated top face eroded by this margin (where "
        "a suction cup of this radius fits entirely on the face; a face too small keeps its centre); 0: the "
        "paper's uniform positive; execute's cup radius (0.0075) labels where the cup seals",
    )
    mined_negatives: int = Field(
        0,
        ge=0,
        description="training negatives found by gradient ascent on the current Θ: this many of the uniform "
        "negatives climb mined_steps steps of `optimize`'s Adam and are added as negatives, except those that "
        "end on a top face (within mined_margin of its height); 0: none",
    )
    mined_steps: int = Field(4, ge=1, le=64, description="Adam steps the mined negatives climb")
    mined_lr: float = Field(
        0.05, gt=0, le=1, description="the mined negatives' first Adam step size (metres), times 0.8 per step"
    )
    mined_margin: float = Field(
        0.002,
        ge=0,
        le=0.05,
        description="metres: a mined point this close to a top face's height (above it) is a grasp",
    )
    backbone_training: Literal["frozen", "finetune"] = Field(
        "frozen",
        description="with --backbone RUN: frozen (the paper: Ω and Φ fixed, only Ψ trained) or finetune (Ω and "
        "Φ train with Ψ, at backbone_lr_factor x lr)",
    )
    backbone_lr_factor: float = Field(
        0.1, gt=0, le=1, description="finetune only: Ω's and Φ's learning rate as a share of lr"
    )
    train_episodes: int | None = Field(
        None,
        ge=1,
        description="train on the first N episodes of --data only (label-efficiency studies); None: all of them",
    )
    joint_model: dict[str, Any] = Field(
        default_factory=dict,
        description="--backbone none: ModelConfig fields over the pretrain preset's (e.g. vit_name: none); "
        "with a backbone run they must agree with its model",
    )
    view_subsets: bool = Field(
        True,
        description="fused models only: each step conditions on a random non-empty subset of the views, "
        "so that Θ(g, {o_i}) works for --views 1 and 3",
    )
    precision: Literal["auto", "fp32", "bf16"] = Field(
        "auto", description="bf16 autocast for Θ's layers, or fp32; auto = bf16 where the hardware runs it natively"
    )
    seed: int = Field(0, ge=0, lt=1 << 63, description="seed of the candidates and the batch order")

    @model_validator(mode="after")
    def _check_near(self) -> TransferConfig:
        lo, hi = self.near_distance
        if not 0 < lo <= hi <= 1.0:
            raise ValueError("near_distance must be [min, max] in metres with 0 < min <= max <= 1")
        if self.near_negatives >= self.candidates:
            raise ValueError("near_negatives must be fewer than candidates (one candidate is the positive)")
        placed = self.near_negatives + self.beside_negatives + self.hole_negatives
        if placed >= self.candidates:
            raise ValueError(
                "near_negatives + beside_negatives + hole_negatives must be fewer than candidates (one candidate "
                "is the positive)"
            )
        if self.mined_negatives > self.candidates - 1 - placed:
            raise ValueError(
                "mined_negatives must be at most the uniform negatives "
                "(candidates - 1 - near_negatives - beside_negatives - hole_negatives): they start from them"
            )
        lo, hi = self.beside_distance
        if not 0 < lo <= hi <= 1.0:
            raise ValueError("beside_distance must be [min, max] in metres with 0 < min <= max <= 1")
        return self

    def fingerprint_dump(self) -> dict[str, Any]:
        """The config as a run's fingerprint sees it: `FINGERPRINT_NEUTRAL` fields at their defaults left out."""
        doc = self.model_dump(mode="json")
        for key in FINGERPRINT_NEUTRAL:
            if getattr(self, key) == type(self).model_fields[key].default:
                doc.pop(key)
        return doc


def check_backbone_agrees(model: ModelConfig, joint_model: dict[str, Any], backbone: Path) -> None:
    """A preset's joint_model (its Ω, Φ shapes) must describe the backbone run's model, or the preset's
    other choices were made for another network."""
    have = model.model_dump(mode="json")
    for key, value in joint_model.items():
        if key not in have:
            raise UsageError(f"joint_model key '{key}' is not a model field", hint=f"use one of {', '.join(have)}")
        want = list(value) if isinstance(value, tuple) else value
        if have[key] != want:
            raise UsageError(
                f"the preset's joint_model.{key}={value!r} does not match backbone {backbone} ({key}={have[key]!r})",
                hint="pretrain with the matching pretrain preset (cpu-fused for transfer --preset cpu-fused), "
                "or use --backbone none",
            )


def joint_model_config(
    preset: str, image_size: tuple[int, int], overrides: dict[str, Any] | None = None
) -> ModelConfig:
    """Ω, Φ shapes for the no-NeRF baseline: those the pretrain preset of the same name uses
    (`MODEL_SIZES`), with the transfer config's ``joint_model`` overrides, at the dataset's image size."""
    data = {**ModelConfig.model_validate(MODEL_SIZES[preset]).model_dump(), **(overrides or {})}
    data["image_size"] = tuple(image_size)
    try:
        return ModelConfig.model_validate(data)
    except Exception as exc:  # pydantic: image size not divisible by 16
        raise ValidationError(
            f"no-NeRF model (joint_model {overrides or {}}) at image size {image_size}: {exc}"
        ) from exc


def grasp_model_fingerprint(
    cfg: TransferConfig,
    backbone: str | None,
    vit_init: VitInit | None,
    model: ModelConfig,
    data: str,
    val_data: str | None,
) -> str:
    """A grasp-model run's skip key: its config as fingerprints see it, the backbone run's fingerprint, the
    ViT init, Ω's and Φ's shapes and the training (and --val-data) datasets' fingerprints. No code version:
    a release keeps every trained model's fingerprint."""
    return json_fingerprint(
        {
            "kind": "grasp_model",
            "config": cfg.fingerprint_dump(),
            "backbone": backbone,
            "vit_init": vit_init.model_dump(mode="json") if vit_init else None,
            "model": model.model_dump(mode="json"),
            "data": data,
            "val_data": val_data,
        }
    )
