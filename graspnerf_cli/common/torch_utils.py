"""Small torch helpers shared by the training and grasping stages."""

from __future__ import annotations

import os
import random

import numpy as np


def pick_device(name: str = "auto"):
    import torch

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        from .errors import UsageError

        raise UsageError(f"device '{name}' was asked for but CUDA is not available", hint="use --device cpu")
    return torch.device(name)


def seed_everything(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    os.environ.setdefault("PYTHONHASHSEED", str(seed))
