"""Volume rendering against analytic transmittance, and importance sampling."""

import math

import torch

from graspnerf_cli.model import RenderConfig, composite, render_rays
from graspnerf_cli.model.render import importance_samples, stratified_samples


def test_constant_density_matches_analytic_transmittance():
    sigma0, colour = 3.0, torch.tensor([0.2, 0.6, 0.9])
    near = torch.tensor([[0.5, 1.0, 0.0]])
    far = torch.tensor([[1.0, 1.8, 0.0]])  # the last ray has zero length (missed the box)
    cfg = RenderConfig(n_coarse=7, n_fine=5, background="white")

    def field(x, d):
        return colour.expand(*x.shape[:-1], 3), torch.full(x.shape[:-1], sigma0)

    o = torch.zeros(1, 3, 3)
    d = torch.tensor([[[0.0, 0.0, 1.0]] * 3])
    out = render_rays(field, o, d, near, far, cfg, perturb=True, generator=torch.Generator().manual_seed(0))
    trans = torch.exp(-sigma0 * (far - near))  # exact for a constant field, whatever the samples
    expected = (1 - trans)[..., None] * colour + trans[..., None] * 1.0
    assert torch.allclose(out.rgb_fine, expected, atol=1e-6)
    assert torch.allclose(out.rgb_coarse, expected, atol=1e-6)
    assert torch.allclose(out.acc, 1 - trans, atol=1e-6)
    assert torch.allclose(out.rgb_fine[0, 2], torch.ones(3))


def test_composite_opaque_slab_depth():
    # density only in [1.2, 1.4]: very opaque, so the depth lies in that slab and acc ~ 1
    t = torch.linspace(1.0, 2.0, 201)[None, None]
    sigma = ((t > 1.2) & (t < 1.4)).float() * 500.0
    rgb = torch.ones(1, 1, 201, 3) * 0.5
    col, w, depth, acc = composite(rgb, sigma, t, torch.tensor([[1.0]]), torch.tensor([[2.0]]), 0.0)
    assert acc.item() > 0.999
    assert 1.2 <= depth.item() <= 1.22
    assert math.isclose(col[0, 0, 0].item(), 0.5, rel_tol=1e-3)


def test_stratified_samples_inside_bins():
    near, far = torch.tensor([[1.0]]), torch.tensor([[3.0]])
    t = stratified_samples(near, far, 4, perturb=True, generator=torch.Generator().manual_seed(1))
    bins = torch.floor((t - 1.0) / 0.5)
    assert bins.tolist() == [[[0.0, 1.0, 2.0, 3.0]]]


def test_importance_samples_follow_weights():
    near, far = torch.tensor([[0.0]]), torch.tensor([[1.0]])
    t = stratified_samples(near, far, 10, perturb=False)
    w = torch.zeros(1, 1, 10)
    w[..., 7] = 1.0  # all mass in the interval around t = 0.75
    fine = importance_samples(t, w, near, far, 64, perturb=True, generator=torch.Generator().manual_seed(0))
    inside = ((fine >= 0.7) & (fine <= 0.8)).float().mean().item()
    assert inside > 0.95
