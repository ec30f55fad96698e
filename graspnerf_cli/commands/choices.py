"""Option choices shared by several commands."""

from __future__ import annotations

from enum import Enum


class PrecisionChoice(str, Enum):
    auto = "auto"
    fp32 = "fp32"
    bf16 = "bf16"


PRECISION_HELP = "auto: bf16 where the hardware runs it natively (CUDA bf16, CPU AMX/AVX512-BF16), else fp32."
