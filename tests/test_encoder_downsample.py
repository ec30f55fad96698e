"""Ω's local CNN on an average-pooled image (`local_downsample`) or at full resolution (`local_stride` 1):
map sizes, and features at pixels."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from graspnerf_cli.model.config import ModelConfig
from graspnerf_cli.model.encoder import Encoder


def _twins(layers: int, **other) -> tuple[Encoder, Encoder, torch.Tensor]:
    """A no-ViT encoder, one with ``other`` set and the same weights, and a batch of 64x80 images."""
    torch.manual_seed(0)
    base = Encoder(ModelConfig(vit_name="none", image_size=(64, 80), local_layers=layers))
    changed = Encoder(ModelConfig(vit_name="none", image_size=(64, 80), local_layers=layers, **other))
    changed.load_state_dict(base.state_dict())
    return base, changed, torch.rand(2, 3, 64, 80)


def test_local_downsample_halves_the_map_and_reads_the_pooled_image():
    full, half, images = _twins(1, local_downsample=2)
    assert full(images).shape == (2, 32, 32, 40)
    out = half(images)
    assert out.shape == (2, 32, 16, 20)
    # The downsampled encoder is the full one applied to the 2x2 box-filtered image.
    pooled = F.avg_pool2d(images, 2)
    torch.testing.assert_close(out, full.local_branch(pooled))


def test_local_downsample_with_a_vit_is_upsampled_to_the_global_map():
    enc = Encoder(ModelConfig(image_size=(64, 80), local_downsample=4))
    assert enc(torch.rand(1, 3, 64, 80)).shape == (1, 64 + 32, 32, 40)


def test_local_stride_one_keeps_full_resolution_and_the_same_stem_at_every_pixel():
    half, full, images = _twins(0, local_stride=1)
    out = full(images)
    assert out.shape == (2, 32, 64, 80)
    # The stride-2 map is the stride-1 map at the even pixels (both pad by one).
    torch.testing.assert_close(half(images), out[:, :, ::2, ::2])


def test_feature_map_size_is_the_encoders_output_size():
    images = torch.rand(1, 3, 64, 80)
    for kw in ({}, {"local_stride": 1}, {"local_downsample": 2}, {"local_stride": 1, "local_downsample": 4}):
        cfg = ModelConfig(vit_name="none", image_size=(64, 80), local_layers=0, **kw)
        assert tuple(Encoder(cfg)(images).shape[-2:]) == cfg.feature_map_size, kw
    assert ModelConfig(image_size=(64, 80), local_stride=1).feature_map_size == (32, 40)  # the ViT's map


def test_local_stride_is_left_out_of_the_dump_at_its_default():
    # Runs made before the option existed keep their fingerprints.
    assert "local_stride" not in ModelConfig().model_dump()
    assert ModelConfig(local_stride=1).model_dump()["local_stride"] == 1
    assert ModelConfig.model_validate(ModelConfig(local_stride=1).model_dump()).local_stride == 1
