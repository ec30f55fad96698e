"""γ, Ω and Φ: shapes, values, block outputs, feature sampling convention."""

import math

import pytest
import torch

from graspnerf_cli.model import ModelConfig, VisionNeRF
from graspnerf_cli.model.encoding import encoded_dim, positional_encoding
from graspnerf_cli.model.visionnerf import sample_features

SMALL = ModelConfig(image_size=(32, 48), reassemble_dim=16, global_dim=8, local_dim=8, mlp_width=32, mlp_blocks=3)


def test_positional_encoding_values():
    x = torch.tensor([[0.25, -0.5, 1.0]])
    g = positional_encoding(x, 3)
    assert g.shape == (1, encoded_dim(3)) == (1, 21)
    assert torch.equal(g[0, :3], x[0])
    for k in range(3):
        f = (2**k) * math.pi
        assert torch.allclose(g[0, 3 + 6 * k : 6 + 6 * k], torch.sin(f * x[0]), atol=1e-6)
        assert torch.allclose(g[0, 6 + 6 * k : 9 + 6 * k], torch.cos(f * x[0]), atol=1e-6)
    assert torch.equal(positional_encoding(x, 0), x)


def test_encoder_output_shape():
    model = VisionNeRF(SMALL)
    feats = model.encode(torch.rand(2, 3, 32, 48))
    assert feats.shape == (2, SMALL.feature_dim, 16, 24)
    with pytest.raises(ValueError, match="expects"):
        model.encode(torch.rand(1, 3, 64, 48))


def test_query_outputs_and_blocks():
    model = VisionNeRF(SMALL)
    feats = model.encode(torch.rand(2, 3, 32, 48))
    K = torch.tensor([[40.0, 0, 23.5], [0, 40.0, 15.5], [0, 0, 1]]).expand(2, 3, 3)
    E = torch.eye(4).expand(2, 4, 4)
    x = torch.rand(2, 50, 3) + torch.tensor([0.0, 0.0, 1.0])
    d = torch.nn.functional.normalize(torch.randn(2, 50, 3), dim=-1)
    out = model.query(feats, K, E, x, d)
    assert out.rgb.shape == (2, 50, 3) and out.sigma.shape == (2, 50)
    assert len(out.blocks) == SMALL.mlp_blocks and all(b.shape == (2, 50, 32) for b in out.blocks)
    assert (out.rgb >= 0).all() and (out.rgb <= 1).all() and (out.sigma >= 0).all()
    # gradients reach x (the grasp head optimises positions through query)
    x.requires_grad_(True)
    model.query(feats, K, E, x, d).blocks[-1].sum().backward()
    assert x.grad is not None and x.grad.abs().sum() > 0


def test_feature_sampling_pixel_centre_convention():
    # a map at H/2 whose value is its own column index: image pixel centre u = 2j + 0.5 lies on column j
    feats = torch.arange(24.0).view(1, 1, 1, 24).expand(1, 1, 16, 24).contiguous()
    uv = torch.tensor([[[0.5, 10.0], [2.5, 10.0], [46.5, 3.0], [1.5, 0.0]]])
    got = sample_features(feats, uv, (32, 48))[0, :, 0]
    assert torch.allclose(got, torch.tensor([0.0, 1.0, 23.0, 0.5]), atol=1e-5)


def test_bad_config_rejected():
    with pytest.raises(ValueError, match="divisible by 16"):
        ModelConfig(image_size=(30, 48))
