"""The data of `graspnerf transfer`: the observations of a split in memory, the held-out split by
whole episodes, the first episodes of a dataset, and the cache of Ω's features (frozen backbone)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..common.errors import ValidationError
from ..model.grasp_head import GraspSuccessModel
from ..model.load import encode_observations
from .candidates import demonstrated_faces, other_top_faces


@dataclass
class ObservationSet:
    """All scenes of a split in memory: each scene gives three observations (its cameras).

    rgb (S, 3, H, W, 3) uint8, K (S, 3, 3, 3), E (S, 3, 4, 4), faces[s] (F, 4, 3) of the demonstrated
    object; scene_ids are indices into the dataset.
    """

    rgb: np.ndarray
    K: np.ndarray
    E: np.ndarray
    faces: list[np.ndarray]
    scene_ids: list[int]
    others: list[np.ndarray] = field(default_factory=list)  # other objects' top faces (G, 4, 3) per scene

    @property
    def scenes(self) -> int:
        return len(self.scene_ids)

    @property
    def observations(self) -> int:
        return self.scenes * self.rgb.shape[1]

    def split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observation indices -> (scene, camera) index arrays."""
        V = self.rgb.shape[1]
        return obs // V, obs % V


def load_observations(ds: Any, indices: list[int]) -> ObservationSet:
    """Read the scenes ``indices`` of an open dataset; every one must record a demonstrated grasp."""
    rgb, K, E, faces, others = [], [], [], [], []
    for i in indices:
        scene = ds[i]
        try:
            faces.append(demonstrated_faces(scene.top_faces, scene.top_face_count, scene.grasp_object))
        except ValidationError as exc:
            raise ValidationError(
                f"dataset {ds.ref}: scene {i} has no demonstrated grasp (grasp_object={scene.grasp_object})",
                hint="transfer needs scenes with demonstrated grasps (gen-scenes writes them for every task)",
            ) from exc
        others.append(other_top_faces(scene.top_faces, scene.top_face_count, scene.obj_count, scene.grasp_object))
        rgb.append(scene.rgb)
        K.append(scene.intrinsics)
        E.append(scene.extrinsics)
    return ObservationSet(np.stack(rgb), np.stack(K), np.stack(E), faces, list(indices), others)


def heldout_split(episodes: list[int], fraction: float, max_scenes: int) -> tuple[list[int], list[int]]:
    """(train, held-out) scene indices; whole episodes are held out (the last ones), so that no
    held-out scene shares its objects and poses with a training scene."""
    unique = sorted(set(episodes))
    n_out = math.ceil(len(unique) * fraction) if fraction > 0 else 0
    if n_out >= len(unique):
        n_out = len(unique) - 1  # always keep something to train on
    out_eps = set(unique[len(unique) - n_out :]) if n_out > 0 else set()
    train = [i for i, e in enumerate(episodes) if e not in out_eps]
    held = [i for i, e in enumerate(episodes) if e in out_eps][:max_scenes]
    return train, held


class FeatureCache:
    """Ω's output for every observation of an ObservationSet, computed once (frozen backbone)."""

    def __init__(self, model: GraspSuccessModel, obs: ObservationSet, dtype: torch.dtype, device: torch.device):
        self.device = device
        feats = []
        for s in range(obs.scenes):  # one scene (3 views) per encoder call keeps memory bounded
            f = encode_observations(model, obs.rgb[s], obs.K[s], obs.E[s])
            feats.append(f.to(dtype))
        self.feats = torch.stack(feats)  # (S, V, C, h, w)

    def get(self, scene: np.ndarray, cam: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
        return self.feats[torch.as_tensor(scene), torch.as_tensor(cam)].to(self.device, dtype)

    @property
    def nbytes(self) -> int:
        return self.feats.element_size() * self.feats.nelement()


def first_episodes(episodes: list[int], n: int | None) -> list[tuple[int, int]]:
    """(scene index, episode) of the scenes in the first ``n`` episodes (in episode order); all for None."""
    scenes = list(enumerate(episodes))
    if n is None:
        return scenes
    order = sorted(set(episodes))
    if n > len(order):
        raise ValidationError(
            f"train_episodes={n} but the training data has {len(order)} episodes",
            hint=f"use train_episodes <= {len(order)}, or generate more episodes",
        )
    keep = set(order[:n])
    return [(i, e) for i, e in scenes if e in keep]
