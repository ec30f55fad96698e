"""Small torch helpers shared by the training and grasping stages."""

from __future__ import annotations

import os
import random
import re

import numpy as np

DEVICE_PATTERN = re.compile(r"cpu|cuda(:\d+)?")


def pick_device(name: str = "auto"):
    """The torch device of ``--device``: auto, cpu, cuda or cuda:N; anything else is a UsageError."""
    import torch

    from .errors import UsageError

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if not isinstance(name, str) or not DEVICE_PATTERN.fullmatch(name):
        raise UsageError(f"--device {str(name)[:40]!r} is not a device", hint="use auto, cpu, cuda or cuda:N")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError(f"device '{name}' was asked for but CUDA is not available", hint="use --device cpu")
    dev = torch.device(name)
    if dev.index is not None and dev.index >= torch.cuda.device_count():
        raise UsageError(
            f"--device {name}: this machine has {torch.cuda.device_count()} CUDA device(s)",
            hint="use cuda:0 .. cuda:N-1, or cuda",
        )
    return dev


# Device nodes of the GPU drivers torch can use (NVIDIA, AMD ROCm, WSL): without any of them, ``auto`` is the CPU.
_GPU_NODES = ("/dev/nvidiactl", "/dev/nvidia0", "/dev/kfd", "/dev/dxg")


def stage_device(name: str = "auto"):
    """`pick_device`, except that a surely-CPU choice is the name ``"cpu"``, found without importing torch.

    Surely CPU: ``--device cpu``, or ``auto`` on a machine with none of the GPU drivers' device nodes.
    A stage takes its device with this, so that finding its work done never imports torch; its body
    turns the name into a torch device."""
    if name == "cpu" or (name == "auto" and not any(os.path.exists(n) for n in _GPU_NODES)):
        return "cpu"
    return pick_device(name)


def seed_everything(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)
    os.environ.setdefault("PYTHONHASHSEED", str(seed))
