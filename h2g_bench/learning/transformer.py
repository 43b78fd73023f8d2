"""Plain (non-diffusion) transformer pieces shared by the regression and CVAE networks
(ACT, Track2Act's residual refiner, Im2Flow2Act's flow encoders)."""

from __future__ import annotations

import math

import torch
from torch import nn


def sinusoid_table(n: int, d: int) -> torch.Tensor:
    """The fixed sin/cos position table of "Attention is all you need" (n positions × d)."""
    pos = torch.arange(n, dtype=torch.float32)[:, None]
    div = torch.exp(torch.arange(0, d, 2, dtype=torch.float32) * (-math.log(10000.0) / d))
    t = torch.zeros(n, d)
    t[:, 0::2], t[:, 1::2] = torch.sin(pos * div), torch.cos(pos * div)
    return t


def sincos_embed(x: torch.Tensor, dim: int, max_freq: float = 64.0) -> torch.Tensor:
    """Continuous coordinates (..., c) in about [0, 1] → fixed sin/cos features (..., c · dim).

    Frequencies are log-spaced from 1 to ``max_freq`` cycles per unit; it replaces a lookup in a
    pixel grid (Im2Flow2Act's 224² table) without quantising the coordinate.
    """
    if dim % 2:
        raise ValueError(f"sincos_embed needs an even dim, got {dim}")
    freqs = torch.exp(torch.linspace(0.0, math.log(max_freq), dim // 2, device=x.device)) * (2 * math.pi)
    ang = x.unsqueeze(-1) * freqs
    return torch.cat([ang.sin(), ang.cos()], dim=-1).flatten(-2)


def transformer_encoder(dim: int, heads: int, ff: int, dropout: float, layers: int) -> nn.TransformerEncoder:
    """A batch-first post-norm encoder stack (the layer DETR / ACT use)."""
    layer = nn.TransformerEncoderLayer(dim, heads, ff, dropout, batch_first=True)
    return nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
