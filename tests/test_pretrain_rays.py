"""Which target pixels a pretrain step trains on."""

from __future__ import annotations

import numpy as np
import torch

from graspnerf_cli.model.rays import pixel_rays
from graspnerf_cli.presets import resolve
from graspnerf_cli.training.nerf_data import load_views
from graspnerf_cli.training.pretrain_body import _choose_views, _draw


def _pixels_of(batch, views, scene: int, cam: int) -> np.ndarray:
    """Recover the drawn pixels' flat indices by matching their rays against every pixel's ray."""
    h, w = views.image_size
    vv, uu = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    uv = torch.from_numpy(np.stack([uu.ravel(), vv.ravel()], -1)).double()[None]
    _, d = pixel_rays(torch.from_numpy(views.K[scene, cam])[None], torch.from_numpy(views.E[scene, cam])[None], uv)
    drawn = batch["dirs"][0].double()
    return torch.cdist(drawn, d[0]).argmin(dim=1).numpy()


def test_object_ray_fraction_draws_that_share_from_object_pixels(multi_dataset) -> None:
    views = load_views([multi_dataset])
    low, high = multi_dataset.workspace.low, multi_dataset.workspace.high
    train = np.arange(len(views))
    for fraction in (0.0, 1.0):
        cfg = resolve("pretrain", "smoke", object_ray_fraction=fraction, rays_per_step=128)
        on_objects = []
        for step in range(4):
            batch, *_ = _draw(views, train, cfg, step, 0, low, high, "cpu")
            _, scene, _, target = _choose_views(views, train, cfg, step, 0)  # the choice _draw made
            pix = _pixels_of(batch, views, scene, target)
            on_objects.append(views.objects[scene, target].reshape(-1)[pix].mean())
        if fraction == 1.0:
            assert min(on_objects) == 1.0
        else:
            # Objects cover a few percent of the box pixels: uniform rays rarely hit them.
            assert np.mean(on_objects) < 0.3
