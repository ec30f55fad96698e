"""The matmul peak that every benchmark divides by, measured in the benchmark's own process."""

from __future__ import annotations

import time

import torch


def matmul_peak(dtype: torch.dtype = torch.float32, n: int = 4096, reps: int = 5) -> float:
    """GFLOP/s of an n x n matmul in ``dtype`` here, best of ``reps`` after one warm-up."""
    a = torch.randn(n, n).to(dtype)
    b = torch.randn(n, n).to(dtype)
    a @ b
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best / 1e9
