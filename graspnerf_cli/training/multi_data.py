"""Several datasets read as one (``transfer --data A --data B``): scenes concatenated in the given order.

One dataset is passed through unchanged, so single-dataset runs keep their fingerprints. With several,
every input must have the same image size and workspace (exit 2 otherwise). Scene ``i`` of the
concatenation is scene ``i - offset_k`` of dataset ``k``; its ``episode`` becomes
``k * MAX_EPISODES + episode`` so that episodes of different datasets never share an id (whole-episode
held-out splits stay whole).
"""

from __future__ import annotations

import bisect
import dataclasses
from typing import Any

import numpy as np

from ..common.atomic import fingerprint as json_fingerprint
from ..common.errors import UsageError, ValidationError


class ConcatDatasets:
    """The read-only part of ``Dataset`` that training uses: ref, fingerprint, image_size, workspace,
    len, indexing and iteration."""

    def __init__(self, datasets: list[Any]):
        if len(datasets) < 2:
            raise ValueError("ConcatDatasets needs two or more datasets")
        sizes = {tuple(d.image_size) for d in datasets}
        if len(sizes) > 1:
            listing = ", ".join(f"{d.ref} {d.image_size[0]}x{d.image_size[1]}" for d in datasets)
            raise UsageError(f"--data datasets have different image sizes ({listing})", hint="train on one image size")
        spaces = {(tuple(map(float, d.workspace.low)), tuple(map(float, d.workspace.high))) for d in datasets}
        if len(spaces) > 1:
            raise UsageError(
                f"--data datasets have different workspaces ({', '.join(d.ref for d in datasets)})",
                hint="train on datasets of one workspace",
            )
        self.datasets = list(datasets)
        self._starts = np.cumsum([0] + [len(d) for d in datasets]).tolist()

    @property
    def ref(self) -> str:
        return "+".join(d.ref for d in self.datasets)

    @property
    def fingerprint(self) -> str:
        """sha256 over the inputs' fingerprints, in order."""
        return json_fingerprint([d.fingerprint for d in self.datasets])

    @property
    def image_size(self) -> tuple[int, int]:
        return tuple(self.datasets[0].image_size)  # type: ignore[return-value]

    @property
    def workspace(self):
        return self.datasets[0].workspace

    def __len__(self) -> int:
        return self._starts[-1]

    def locate(self, index: int) -> tuple[int, int]:
        """(dataset number, scene index in it) of a scene of the concatenation."""
        if not 0 <= index < len(self):
            raise IndexError(f"scene {index} out of range 0..{len(self) - 1}")
        k = bisect.bisect_right(self._starts, index) - 1
        return k, index - self._starts[k]

    def __getitem__(self, index: int):
        from ..data.manifest import MAX_EPISODES

        k, local = self.locate(int(index))
        scene = self.datasets[k][local]
        return dataclasses.replace(scene, episode=k * MAX_EPISODES + int(scene.episode))

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]


def open_training_data(refs: str | list[str]) -> tuple[Any, list[Any]]:
    """(the dataset transfer trains on, the opened inputs): one dataset as is, several concatenated."""
    from ..data import open_dataset

    refs = [refs] if isinstance(refs, str) else list(refs)
    if not refs:
        raise UsageError("no training data", hint="pass --data REF (repeatable)")
    opened = [open_dataset(r, verify_bytes=True) for r in refs]
    for d in opened:
        if len(d) == 0:
            raise ValidationError(f"dataset {d.ref} is empty", hint="generate scenes with `graspnerf gen-scenes`")
    fps = [d.fingerprint for d in opened]
    if len(set(fps)) < len(fps):
        raise UsageError("the same dataset is given twice to --data", hint="name each dataset once")
    return (opened[0] if len(opened) == 1 else ConcatDatasets(opened)), opened
