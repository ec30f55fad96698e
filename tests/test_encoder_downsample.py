"""Ω's local CNN on an average-pooled image (`local_downsample`): map sizes, and features at pixels."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from graspnerf_cli.model.config import ModelConfig
from graspnerf_cli.model.encoder import Encoder


def test_local_downsample_halves_the_map_and_reads_the_pooled_image():
    torch.manual_seed(0)
    images = torch.rand(2, 3, 64, 80)
    full = Encoder(ModelConfig(vit_name="none", image_size=(64, 80), local_layers=1))
    half = Encoder(ModelConfig(vit_name="none", image_size=(64, 80), local_layers=1, local_downsample=2))
    half.load_state_dict(full.state_dict())  # the same weights: only the input differs
    assert full(images).shape == (2, 32, 32, 40)
    out = half(images)
    assert out.shape == (2, 32, 16, 20)
    # The downsampled encoder is the full one applied to the 2x2 box-filtered image.
    pooled = F.avg_pool2d(images, 2)
    torch.testing.assert_close(out, full.local_branch(pooled))


def test_local_downsample_with_a_vit_is_upsampled_to_the_global_map():
    enc = Encoder(ModelConfig(image_size=(64, 80), local_downsample=4))
    assert enc(torch.rand(1, 3, 64, 80)).shape == (1, 64 + 32, 32, 40)
