"""Loading ViT weights through timm's own pretrained path (position embedding resized)."""

import pytest
import timm
import torch
from safetensors.torch import save_file
from timm.layers import resample_abs_pos_embed

from graspnerf_cli.common.errors import UsageError, ValidationError
from graspnerf_cli.model import ModelConfig, VisionNeRF
from graspnerf_cli.model.vit_weights import init_vit

CFG = ModelConfig(image_size=(32, 48), reassemble_dim=16, global_dim=8, local_dim=8, mlp_width=32, mlp_blocks=2)


@pytest.fixture(scope="module")
def source_vit():
    torch.manual_seed(3)
    return timm.create_model(CFG.vit_name)  # 224x224, with its 1000-class head


@pytest.mark.parametrize("suffix", [".safetensors", ".pth"])
def test_weights_file_reproduces_weights(tmp_path, source_vit, suffix):
    state = {k: v.contiguous() for k, v in source_vit.state_dict().items()}
    path = tmp_path / f"vit{suffix}"
    save_file(state, str(path)) if suffix == ".safetensors" else torch.save(state, path)
    model = VisionNeRF(CFG)
    init = init_vit(model.encoder, CFG, file=path)
    assert init.source == "file" and init.file_sha256
    loaded = model.encoder.vit.state_dict()
    for key, value in loaded.items():
        if key == "pos_embed":
            continue
        assert torch.equal(value, state[key]), key
    # the 14x14 grid of the file was resampled to our 2x3 patch grid, the class token kept
    expected = resample_abs_pos_embed(state["pos_embed"], new_size=(2, 3), num_prefix_tokens=1)
    assert loaded["pos_embed"].shape == (1, 7, 192)
    assert torch.allclose(loaded["pos_embed"], expected, atol=1e-6)


def test_random_init_warns():
    model = VisionNeRF(CFG)
    with pytest.warns(UserWarning, match="random initialisation"):
        assert init_vit(model.encoder, CFG).source == "random"


def test_wrong_architecture_file(tmp_path):
    other = timm.create_model("vit_small_patch16_224")
    path = tmp_path / "small.safetensors"
    save_file({k: v.contiguous() for k, v in other.state_dict().items()}, str(path))
    with pytest.raises(ValidationError, match="does not fit"):
        init_vit(VisionNeRF(CFG).encoder, CFG, file=path)


def test_missing_file(tmp_path):
    with pytest.raises(UsageError, match="does not exist"):
        init_vit(VisionNeRF(CFG).encoder, CFG, file=tmp_path / "nope.safetensors")
