"""Diffusion Policy's ConditionalUnet1D (Chi et al., RSS 2023; reference §5), pure PyTorch.

A 1-D temporal U-Net over the action sequence with FiLM conditioning on [diffusion-step
embedding, global observation feature] in every residual block. Used by the ``diffusion-policy``
single-stage baseline; Track2Act and Im2Flow2Act reuse it.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class SinusoidalPosEmb(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / (half - 1))
        args = t.float()[:, None] * freqs[None]
        return torch.cat([args.sin(), args.cos()], dim=-1)


class Conv1dBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, kernel: int, n_groups: int = 8):
        super().__init__()
        self.block = nn.Sequential(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(n_groups, c_out),
                                   nn.Mish())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(x)


class ConditionalResidualBlock1D(nn.Module):
    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int = 5, n_groups: int = 8):
        super().__init__()
        self.blocks = nn.ModuleList([Conv1dBlock(c_in, c_out, kernel, n_groups),
                                     Conv1dBlock(c_out, c_out, kernel, n_groups)])
        self.c_out = c_out
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))  # FiLM scale and bias
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.blocks[0](x)
        scale, bias = self.cond_encoder(cond).unsqueeze(-1).chunk(2, dim=1)
        h = self.blocks[1](scale * h + bias)
        return h + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """(B, T, D_a) noisy actions, (B,) steps, (B, G) global condition → (B, T, D_a)."""

    def __init__(self, action_dim: int, global_cond_dim: int, step_embed_dim: int = 256,
                 down_dims: tuple[int, ...] = (256, 512, 1024), kernel: int = 5, n_groups: int = 8):
        super().__init__()
        dsed = step_embed_dim
        self.step_encoder = nn.Sequential(SinusoidalPosEmb(dsed), nn.Linear(dsed, 4 * dsed), nn.Mish(),
                                          nn.Linear(4 * dsed, dsed))
        cond_dim = dsed + global_cond_dim
        dims = [action_dim, *down_dims]
        in_out = list(zip(dims[:-1], dims[1:]))
        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(in_out):
            last = i == len(in_out) - 1
            self.down.append(nn.ModuleList([
                ConditionalResidualBlock1D(a, b, cond_dim, kernel, n_groups),
                ConditionalResidualBlock1D(b, b, cond_dim, kernel, n_groups),
                nn.Conv1d(b, b, 3, 2, 1) if not last else nn.Identity()]))
        mid = down_dims[-1]
        self.mid = nn.ModuleList([ConditionalResidualBlock1D(mid, mid, cond_dim, kernel, n_groups) for _ in range(2)])
        self.up = nn.ModuleList()
        for a, b in reversed(in_out[1:]):
            self.up.append(nn.ModuleList([
                ConditionalResidualBlock1D(2 * b, a, cond_dim, kernel, n_groups),
                ConditionalResidualBlock1D(a, a, cond_dim, kernel, n_groups),
                nn.ConvTranspose1d(a, a, 4, 2, 1)]))
        self.final = nn.Sequential(Conv1dBlock(down_dims[0], down_dims[0], kernel, n_groups),
                                   nn.Conv1d(down_dims[0], action_dim, 1))
        self.levels = len(down_dims)

    def forward(self, sample: torch.Tensor, t: torch.Tensor, global_cond: torch.Tensor) -> torch.Tensor:
        if sample.shape[1] % (2 ** (self.levels - 1)):
            raise ValueError(f"horizon {sample.shape[1]} must be divisible by {2 ** (self.levels - 1)}")
        x = sample.transpose(1, 2)
        cond = torch.cat([self.step_encoder(t), global_cond], dim=-1)
        skips = []
        for r1, r2, down in self.down:
            x = r2(r1(x, cond), cond)
            skips.append(x)
            x = down(x)
        for m in self.mid:
            x = m(x, cond)
        for r1, r2, up in self.up:
            x = r2(r1(torch.cat([x, skips.pop()], dim=1), cond), cond)
            x = up(x)
        return self.final(x).transpose(1, 2)
