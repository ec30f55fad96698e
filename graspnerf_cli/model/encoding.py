"""γ: the NeRF positional encoding, applied to positions and (as the paper does) to directions."""

from __future__ import annotations

import math

import torch


def encoded_dim(n_freqs: int) -> int:
    """Channels of γ for a 3-vector: the raw input plus a sin and a cos per frequency and axis."""
    return 3 + 3 * 2 * n_freqs


def positional_encoding(x: torch.Tensor, n_freqs: int) -> torch.Tensor:
    """γ(x) = [x, sin(2^0 π x), cos(2^0 π x), ..., sin(2^(M-1) π x), cos(2^(M-1) π x)].

    x: (..., 3) -> (..., 3 + 6M). Sines of all axes for one frequency come before their cosines.
    """
    if n_freqs == 0:
        return x
    freqs = (2.0 ** torch.arange(n_freqs, device=x.device, dtype=x.dtype)) * math.pi  # (M,)
    angles = x[..., None, :] * freqs[:, None]  # (..., M, 3)
    enc = torch.cat([torch.sin(angles), torch.cos(angles)], dim=-1)  # (..., M, 6)
    return torch.cat([x, enc.flatten(-2)], dim=-1)
