"""ModelConfig: every size of Ω (encoder) and Φ (NeRF MLP) and of the renderer. Stored in the run manifest."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..common.dumps import OmitsAddedDefaults

NO_VIT = "none"


class ModelConfig(OmitsAddedDefaults):
    """Shapes of the VisionNeRF. Two runs with equal configs have weights of equal shapes."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    # Ω, global branch: a timm ViT at the dataset's image size.
    vit_name: str = Field(
        "vit_tiny_patch16_224",
        description="timm model name of the ViT (patch 16), or 'none': Ω is the local CNN alone (no global branch).",
    )
    image_size: tuple[int, int] = Field((128, 160), description="Input H, W in pixels; both divisible by 16.")
    vit_blocks: tuple[int, int, int, int] | None = Field(
        None, description="The four ViT blocks whose tokens are reassembled; None = evenly spaced, last included."
    )
    reassemble_dim: int = Field(64, gt=0, description="Channels of each DPT reassembled/fused map.")
    global_dim: int = Field(64, gt=0, description="Channels of the global (ViT) feature at H/2.")
    # Ω, local branch: a small CNN at H/2.
    local_dim: int = Field(32, gt=0, description="Channels of the local (CNN) feature at H/2.")
    local_layers: int = Field(2, ge=0, description="Residual 3x3 conv layers of the local CNN after its stem.")
    local_downsample: Literal[1, 2, 4] = Field(
        1,
        description="The local CNN reads the image average-pooled by this factor: each feature pixel sees "
        "more of the scene, and the CNN is cheaper (its map is upsampled to H/2 when there is a ViT).",
    )
    local_stride: Literal[1, 2] = Field(
        2,
        description="Stride of the local CNN's stem: 2 (its features at H/2) or 1 (at full resolution, where a "
        "dark object's top-face edge is one pixel wide; about 4x the CNN's cost).",
    )
    # At stride 2 a config dumps as before local_stride existed: every earlier run keeps its fingerprint.
    ADDED_FIELDS = ("local_stride",)
    # Φ
    pe_freqs: int = Field(6, ge=0, description="M: frequencies of the positional encoding of x.")
    pe_freqs_dir: int = Field(4, ge=0, description="Frequencies of the positional encoding of d.")
    pe_scale: float = Field(2.0, gt=0, le=1000, description="x (metres, camera frame) is multiplied by this before γ.")
    mlp_width: int = Field(256, gt=0, description="Width of Φ's ResNet MLP blocks.")
    mlp_blocks: int = Field(4, gt=0, description="Number of pre-activation ResNet MLP blocks in Φ.")
    density_activation: Literal["softplus", "relu"] = Field("softplus", description="Activation of the density.")
    # Conditioning on the views (pixelNeRF): one view per query, or all views pooled inside Φ.
    conditioning: Literal["single", "fused"] = Field(
        "single",
        description="single: Φ sees one view (the paper; Θ is summed over views); fused: Φ's first "
        "fused_blocks run per view, are pooled over the views (mean and variance), the rest is shared.",
    )
    fused_blocks: int = Field(1, ge=0, description="fused only: Φ blocks that run per view before the pooling.")

    @model_validator(mode="after")
    def _check(self) -> ModelConfig:
        h, w = self.image_size
        if h % 16 or w % 16 or h <= 0 or w <= 0:
            raise ValueError(f"image_size {self.image_size} must be positive and divisible by 16 (ViT patches)")
        if self.conditioning == "fused" and self.fused_blocks >= self.mlp_blocks:
            raise ValueError(
                f"fused_blocks {self.fused_blocks} must be fewer than mlp_blocks {self.mlp_blocks} "
                "(at least one block runs after the pooling)"
            )
        return self

    @property
    def fused(self) -> bool:
        return self.conditioning == "fused"

    @property
    def has_vit(self) -> bool:
        return self.vit_name != NO_VIT

    @property
    def feature_map_size(self) -> tuple[int, int]:
        """(h, w) of Ω's feature map: H/2 with a ViT; else H / (stride x local_downsample)."""
        h, w = self.image_size
        k = 2 if self.has_vit else self.local_stride * self.local_downsample
        return h // k, w // k

    @property
    def feature_dim(self) -> int:
        """C of encode(): global + local channels (local only without a ViT)."""
        return (self.global_dim if self.has_vit else 0) + self.local_dim


class RenderConfig(BaseModel):
    """How rays are sampled and composited. Not part of the weights' shapes, but stored with them."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_coarse: int = Field(32, gt=0, description="Stratified samples per ray between box entry and exit.")
    n_fine: int = Field(32, ge=0, description="Importance samples per ray drawn from the coarse weights.")
    box_margin: float = Field(
        0.02, ge=0, le=1.0, description="Metres added around the workspace box so the table top (z=0) is inside it."
    )
    background: Literal["white", "black"] = Field(
        "black", description="Colour composited behind the box; rays end on the table inside the box anyway."
    )


class GraspHeadConfig(BaseModel):
    """Shape of Ψ and of the point stencil Θ sums over."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    width: int | None = Field(None, ge=1, description="hidden width of Ψ; None = the width of Φ's blocks")
    blocks: int = Field(2, ge=1, description="pre-activation ResNet MLP blocks in Ψ (the paper: 2)")
    points: int = Field(4, ge=1, description="points along d that Θ sums Ψ over (the paper: 4)")
    spacing: float = Field(
        0.0025, gt=0, le=0.1, description="distance between those points, metres (the paper: 2.5 mm)"
    )
