"""Scenes held in memory for NeRF training: the three views of each scene and the held-out split."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Views:
    """All scenes of the input datasets, concatenated. N scenes, V = 3 cameras."""

    rgb: np.ndarray  # (N, V, H, W, 3) uint8
    K: np.ndarray  # (N, V, 3, 3) float64
    E: np.ndarray  # (N, V, 4, 4) float64 world-to-camera
    episode: np.ndarray  # (N,) int: episode id
    dataset: np.ndarray  # (N,) int: index of the dataset the scene came from
    objects: np.ndarray  # (N, V, H, W) bool: pixels that show an object (segmentation >= 0)
    depth: np.ndarray | None = None  # (N, V, H, W) float32: camera-frame z of each pixel's surface, m

    def __len__(self) -> int:
        return len(self.rgb)

    @property
    def image_size(self) -> tuple[int, int]:
        return int(self.rgb.shape[2]), int(self.rgb.shape[3])


def load_views(datasets) -> Views:
    """Read every scene's images, depths and cameras (500 scenes at 128x160: ~90 MB rgb, ~120 MB depth)."""
    rgb, K, E, ep, src, obj, depth = [], [], [], [], [], [], []
    for d, ds in enumerate(datasets):
        for scene in ds:
            rgb.append(scene.rgb)
            depth.append(scene.depth.astype(np.float32, copy=False))
            obj.append(scene.segmentation >= 0)
            K.append(scene.intrinsics)
            E.append(scene.extrinsics)
            ep.append(int(scene.episode))
            src.append(d)
    return Views(
        np.stack(rgb), np.stack(K), np.stack(E), np.asarray(ep), np.asarray(src), np.stack(obj), np.stack(depth)
    )


def heldout_split(views: Views, n_val: int) -> tuple[np.ndarray, np.ndarray]:
    """(train indices, held-out indices): the last whole episodes (in dataset, episode order) until at
    least ``n_val`` scenes are held out, so no held-out scene shares objects with a training scene.
    At least one episode is always left for training."""
    keys = sorted({(int(d), int(e)) for d, e in zip(views.dataset, views.episode, strict=True)})
    held: set[tuple[int, int]] = set()
    count = 0
    for key in reversed(keys[1:]):
        if count >= n_val:
            break
        held.add(key)
        count += int(((views.dataset == key[0]) & (views.episode == key[1])).sum())
    mask = np.array([(int(d), int(e)) in held for d, e in zip(views.dataset, views.episode, strict=True)], bool)
    return np.flatnonzero(~mask), np.flatnonzero(mask)
