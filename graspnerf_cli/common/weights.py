"""Weight and checkpoint files: byte-reproducible safetensors, the sha256 recorded beside each file
and checked on load, and the check that loaded tensors are finite. `common.runs.RunDir` reads and
writes a run's files through these."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .atomic import sha256_file, write_text_atomic
from .errors import DataCorruptionError, UsageError, ValidationError

HASH_SUFFIX = ".sha256"  # beside weights and each checkpoint: the sha256 of its bytes, checked on load


def hash_path(path: Path) -> Path:
    return path.with_name(path.name + HASH_SUFFIX)


def write_hash(path: Path) -> None:
    """Record the sha256 of a weights or checkpoint file beside it (after the file itself is in place)."""
    write_text_atomic(hash_path(path), sha256_file(path) + "\n")


def check_hash(path: Path, hint: str) -> None:
    """A file whose recorded sha256 (`write_hash`) differs from its bytes is corrupt data (exit 3). Files
    written before hashes were recorded have none and are read as they are."""
    recorded = hash_path(path)
    if not recorded.is_file() or not path.is_file():
        return
    try:
        want = recorded.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataCorruptionError(f"cannot read {recorded}: {exc}", hint=hint) from exc
    if sha256_file(path) != want:
        raise DataCorruptionError(
            f"{path} does not match the sha256 recorded when it was written ({recorded.name})", hint=hint
        )


def safetensors_bytes(tensors: dict[str, Any], metadata: dict[str, str] | None = None) -> bytes:
    """The safetensors file of ``tensors``, byte-reproducible: safetensors writes its JSON header (the
    metadata in particular) in hash-map order, so the header is rewritten with sorted keys, padded with
    spaces to a multiple of 8 bytes as the format asks. Tensor offsets are relative to the data, so they
    do not change."""
    import struct

    from safetensors.torch import save

    raw = save(tensors, metadata=dict(sorted((metadata or {}).items())) or None)
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + raw[8 + n :]


def load_safetensors(path: Path) -> dict[str, Any]:
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        tensors = load_file(str(path))
    except FileNotFoundError as exc:
        raise UsageError(f"weights file {path} does not exist") from exc
    except (SafetensorError, OSError) as exc:
        raise ValidationError(f"weights file {path} is corrupt: {exc}") from exc
    check_finite(tensors, f"weights file {path}")
    return tensors


def check_finite(tensors: dict[str, Any], where: str) -> None:
    """DataCorruptionError (exit 3) naming the first floating-point tensor that holds NaN or an infinity:
    a model with such weights gives NaN scores (or crashes in grid_sample) instead of failing."""
    import torch

    for name, t in tensors.items():
        if torch.is_tensor(t) and t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise DataCorruptionError(
                f"{where}: tensor {name!r} holds NaN or infinite values",
                hint="the file was damaged or written by a diverged run; re-run the stage that wrote it",
            )
