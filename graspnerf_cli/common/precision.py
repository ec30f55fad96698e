"""The precision policy shared by pretrain, transfer, optimize and evaluate: ``auto | fp32 | bf16``.

``auto`` picks bf16 only where the hardware runs it natively (a CUDA device with bf16, or a CPU
whose flags list AMX-BF16 or AVX512-BF16) and fp32 everywhere else: on a CPU without them torch
emulates bf16 matmuls, several times slower than fp32. bf16 is applied as autocast around the
networks' layers; positions, the camera projection, the positional encoding, the losses and the
optimiser state stay fp32 (see ``fp32_region``). The resolved choice, not ``auto``, goes into every
manifest, so a run says what it ran in.
"""

from __future__ import annotations

import contextlib
import functools
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import torch

Requested = Literal["auto", "fp32", "bf16"]
Resolved = Literal["fp32", "bf16"]
BF16_CPU_FLAGS = ("amx_bf16", "avx512_bf16")


@dataclass(frozen=True)
class Precision:
    """A resolved precision: ``name`` is what runs, ``reason`` says why in one line."""

    name: Resolved
    reason: str

    @property
    def bf16(self) -> bool:
        return self.name == "bf16"

    def autocast(self, device: torch.device | str) -> contextlib.AbstractContextManager:
        """bf16 autocast on ``device`` when this precision is bf16; a no-op otherwise."""
        import torch

        return torch.autocast(device_type(device), dtype=torch.bfloat16, enabled=self.bf16)

    def log_line(self, stage: str) -> str:
        return f"{stage}: precision {self.name} ({self.reason})"


@functools.lru_cache(maxsize=1)
def cpu_flags(path: str = "/proc/cpuinfo") -> frozenset[str]:
    """The first CPU's feature flags (Linux); empty where /proc/cpuinfo does not exist."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return frozenset()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in ("flags", "Features"):
            return frozenset(value.split())
    return frozenset()


def device_type(device: torch.device | str) -> str:
    """``"cpu"``, ``"cuda"``, ...: of a torch device or its name ("cuda:1"), without importing torch for a name."""
    return device.split(":")[0] if isinstance(device, str) else device.type


def native_bf16(device: torch.device | str, flags: frozenset[str] | None = None) -> tuple[bool, str]:
    """(whether ``device`` runs bf16 matmuls natively, the evidence in words)."""
    kind = device_type(device)
    if kind == "cuda":
        import torch

        ok = bool(torch.cuda.is_available() and torch.cuda.is_bf16_supported())
        return ok, "CUDA device supports bf16" if ok else "CUDA device without bf16"
    if kind == "cpu":
        have = sorted(set(BF16_CPU_FLAGS) & (cpu_flags() if flags is None else flags))
        if have:
            return True, f"CPU has {', '.join(have)}"
        return False, "CPU has neither amx_bf16 nor avx512_bf16: bf16 would be emulated"
    return False, f"device type {kind} is not known to run bf16 natively"


def resolve_precision(
    requested: str, device: torch.device | str, *, flags: frozenset[str] | None = None, warn: bool = True
) -> Precision:
    """``auto`` -> bf16 where native, else fp32; ``fp32``/``bf16`` as asked (bf16 without native
    support warns about the slowdown; it is allowed, e.g. to measure precision effects)."""
    native, why = native_bf16(device, flags)
    if requested == "auto":
        return Precision("bf16" if native else "fp32", f"auto: {why}")
    if requested == "fp32":
        return Precision("fp32", "asked for")
    if requested == "bf16":
        if not native and warn:
            warnings.warn(
                f"--precision bf16 on hardware without native bf16 ({why}); expect it to run several "
                "times slower than fp32",
                RuntimeWarning,
                stacklevel=2,
            )
        return Precision("bf16", "asked for" if native else f"asked for; {why}")
    from .errors import UsageError

    raise UsageError(f"--precision {requested!r} is not auto, fp32 or bf16")


def fp32_region(x: torch.Tensor) -> contextlib.AbstractContextManager:
    """Autocast off on the device of ``x`` for the code inside: geometry that must stay exact
    (a bf16 camera-frame coordinate half a metre from the camera is only good to about 2 mm)."""
    import torch

    return torch.autocast(x.device.type, enabled=False)
