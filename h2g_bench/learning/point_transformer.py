"""A small Point Transformer (Zhao et al., ICCV 2021) global encoder in pure PyTorch.

Vector self-attention over k nearest neighbours, with a learned relative-position encoding, and
transition-down by farthest-point sampling + kNN max-pooling (reference §9). Two deviations from
the segmentation code, both for small-batch CPU training: LayerNorm instead of BatchNorm (the same
statistics at train and eval time, independent of batch size) and kNN by ``torch.cdist`` + top-k,
which is O(N²) but fast at the few hundred points our configs use.
"""

from __future__ import annotations

import torch
from torch import nn


def knn(query: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """Indices (B, Nq, k) of the k nearest ``points`` (B, N, 3) of each query (B, Nq, 3)."""
    k = min(k, points.shape[1])
    return torch.cdist(query, points).topk(k, dim=-1, largest=False).indices


def gather(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x (B, N, C), idx (B, M, k) → (B, M, k, C)."""
    B, M, k = idx.shape
    flat = idx.reshape(B, M * k, 1).expand(-1, -1, x.shape[-1])
    return torch.gather(x, 1, flat).reshape(B, M, k, x.shape[-1])


def farthest_point_sample(xyz: torch.Tensor, m: int) -> torch.Tensor:
    """Indices (B, m) by iterative FPS, deterministic: starts from the point farthest from the centroid."""
    B, N, _ = xyz.shape
    m = min(m, N)
    idx = torch.zeros(B, m, dtype=torch.long)
    dist = torch.full((B, N), float("inf"))
    far = torch.linalg.norm(xyz - xyz.mean(1, keepdim=True), dim=-1).argmax(-1)
    ar = torch.arange(B)
    for i in range(m):
        idx[:, i] = far
        d = torch.sum((xyz - xyz[ar, far][:, None]) ** 2, dim=-1)
        dist = torch.minimum(dist, d)
        far = dist.argmax(-1)
    return idx


class PointTransformerLayer(nn.Module):
    def __init__(self, dim: int, k: int = 16, share_planes: int = 8):
        super().__init__()
        self.k = k
        self.share = share_planes if dim % share_planes == 0 else 1
        self.q, self.kx, self.v = nn.Linear(dim, dim), nn.Linear(dim, dim), nn.Linear(dim, dim)
        self.pos = nn.Sequential(nn.Linear(3, 3), nn.ReLU(), nn.Linear(3, dim))
        g = dim // self.share
        self.gamma = nn.Sequential(nn.LayerNorm(dim), nn.ReLU(), nn.Linear(dim, g), nn.LayerNorm(g), nn.ReLU(),
                                   nn.Linear(g, g))

    def forward(self, xyz: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        idx = knn(xyz, xyz, self.k)
        q, k, v = self.q(x), gather(self.kx(x), idx), gather(self.v(x), idx)
        delta = self.pos(gather(xyz, idx) - xyz.unsqueeze(2))  # (B, N, k, C)
        w = torch.softmax(self.gamma(k - q.unsqueeze(2) + delta), dim=2)  # (B, N, k, C/share)
        B, N, K, C = v.shape
        vv = (v + delta).reshape(B, N, K, self.share, C // self.share)
        return (vv * w.unsqueeze(3)).sum(2).reshape(B, N, C)


class PointTransformerBlock(nn.Module):
    def __init__(self, dim: int, k: int = 16):
        super().__init__()
        self.lin1, self.n1 = nn.Linear(dim, dim), nn.LayerNorm(dim)
        self.layer, self.n2 = PointTransformerLayer(dim, k), nn.LayerNorm(dim)
        self.lin3, self.n3 = nn.Linear(dim, dim), nn.LayerNorm(dim)

    def forward(self, xyz: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.n1(self.lin1(x)))
        h = torch.relu(self.n2(self.layer(xyz, h)))
        return torch.relu(x + self.n3(self.lin3(h)))


class TransitionDown(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int = 4, k: int = 16):
        super().__init__()
        self.stride, self.k = stride, k
        self.lin, self.norm = nn.Linear(3 + c_in, c_out), nn.LayerNorm(c_out)

    def forward(self, xyz: torch.Tensor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        m = max(1, xyz.shape[1] // self.stride)
        sel = farthest_point_sample(xyz, m)
        new_xyz = torch.gather(xyz, 1, sel[..., None].expand(-1, -1, 3))
        idx = knn(new_xyz, xyz, self.k)
        feats = torch.cat([gather(xyz, idx) - new_xyz.unsqueeze(2), gather(x, idx)], dim=-1)
        return new_xyz, torch.relu(self.norm(self.lin(feats))).max(dim=2).values


class PointTransformerEncoder(nn.Module):
    """(B, N, 3) points + (B, N, F) per-point features → (B, out_dim) global feature.

    ``planes`` gives the width of each stage; stage i > 0 starts with a transition-down by
    ``stride``. Global mean- and max-pooling are concatenated and projected to ``out_dim``.
    """

    def __init__(self, in_features: int = 0, planes: tuple[int, ...] = (32, 64, 128, 256),
                 blocks: tuple[int, ...] = (1, 1, 2, 1), out_dim: int = 256, k: int = 16, stride: int = 4):
        super().__init__()
        if len(planes) != len(blocks):
            raise ValueError("planes and blocks must have the same length")
        self.in_features = in_features
        self.embed = nn.Linear(3 + in_features, planes[0])
        self.stages = nn.ModuleList()
        c_prev = planes[0]
        for i, (c, nb) in enumerate(zip(planes, blocks)):
            down = TransitionDown(c_prev, c, stride, k) if i > 0 else None
            self.stages.append(nn.ModuleDict({
                "down": down if down is not None else nn.Identity(),
                "blocks": nn.ModuleList(PointTransformerBlock(c, k) for _ in range(nb)),
            }))
            c_prev = c
        self.head = nn.Sequential(nn.Linear(2 * c_prev, out_dim), nn.ReLU(), nn.Linear(out_dim, out_dim))

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None = None) -> torch.Tensor:
        if (feats is None) != (self.in_features == 0):
            raise ValueError(f"encoder expects {self.in_features} per-point feature channel(s)")
        x = self.embed(xyz if feats is None else torch.cat([xyz, feats], dim=-1))
        for stage in self.stages:
            if isinstance(stage["down"], TransitionDown):
                xyz, x = stage["down"](xyz, x)
            for blk in stage["blocks"]:
                x = blk(xyz, x)
        return self.head(torch.cat([x.mean(1), x.max(1).values], dim=-1))
