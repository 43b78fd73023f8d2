"""``im2flow2act``: object flow conditioning a diffusion policy (Xu et al. 2024; paper Table 2).

Im2Flow2Act generates an object flow from the demonstration and conditions a diffusion policy on
it. The paper's point is that it "relies on 2D tracking, which introduces errors": so the flow here
is the demonstration's **observed 2-D object point tracks** (``object_tracks_2d`` with their
visibility — the tracker's drift under rotation included), over the manipulation window at
``n_frames`` phases. Nothing else of the demonstration is seen: no hand, no contact map.

Network (:class:`FlowPolicy`, reference §4 at CPU sizes):

- per tracked point: ProjectionHead(initial 3-D point) ⊕ fixed sin/cos embedding of (u, v)
  normalised by the image size (Im2Flow2Act's FlowPos2dConcat, continuous instead of a 224² grid),
  plus a visibility embedding;
- ``state_encoder``: a transformer with a CLS token over the points of one frame → one embedding
  per frame; ``plan_encoder``: a transformer with a CLS token over the frame embeddings → the plan;
- condition = [state of the first frame, Dropout₀.₁(plan)] → ConditionalUnet1D (FiLM) over the whole
  gripper pose sequence (three-keypoint codes), ε-prediction, 50 training steps with the squared
  cosine schedule and DDIM sampling with 16 steps, as Im2Flow2Act trains its policy.

Adaptations, written down: the plan is made once from the start (the benchmark plans open loop), so
the current state is the first flow frame and Im2Flow2Act's time-alignment transformer (which
finds where a closed-loop policy is within the plan) has nothing to align and is omitted, with its
auxiliary loss; there is no proprioception input for the same reason. No yaw augmentation: the
tracks are image coordinates of a fixed camera, which a rotation of the world would not rotate.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from h2g_bench.learning.representations import POSE_DIM, encode_pose
from h2g_bench.learning.samples import DemoInputs, frame_indices, subsample
from h2g_bench.learning.transformer import sincos_embed, transformer_encoder
from h2g_bench.learning.unet1d import ConditionalUnet1D
from h2g_bench.methods.cosmoh2g.config import CosmoH2GConfig
from h2g_bench.methods.cosmoh2g.method import CosmoH2GMethod
from h2g_bench.registry import register_method


@dataclass
class Im2Flow2ActConfig(CosmoH2GConfig):
    yaw_augment: bool = False  # image tracks of a fixed camera do not rotate with the world
    n_track_points: int = 64  # Im2Flow2Act: 128
    flow_depth: int = 2  # state encoder layers (Im2Flow2Act: 4)
    plan_depth: int = 2  # plan encoder layers (Im2Flow2Act: 4)
    plan_dropout: float = 0.1

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.yaw_augment:
            raise ValueError("im2flow2act cannot use yaw_augment: its 2-D tracks would not rotate with the world")
        if self.dim % 8:
            raise ValueError(f"im2flow2act needs dim divisible by 8 (sin/cos of u and v), got {self.dim}")


# Im2Flow2Act's own policy sizes for the paper preset (D 384, depth 4, 8 heads, 128 points, U-Net 256/512/1024,
# AdamW 1e-4, wd 1e-2, batch 52) on top of CosmoH2G's paper preset (32 frames)
I2F_PRESETS: dict[str, dict[str, Any]] = {
    "cpu": {"weight_decay": 1e-2},
    "paper": {"dim": 384, "heads": 8, "flow_depth": 4, "plan_depth": 4, "n_track_points": 128,
              "unet_dims": [256, 512, 1024], "unet_step_embed": 256, "lr": 1e-4, "weight_decay": 1e-2, "batch_size": 52},
    "tiny": {"n_track_points": 16, "flow_depth": 1, "plan_depth": 1, "unet_dims": [16, 32], "unet_step_embed": 16},
}


class FlowPolicy(nn.Module):
    def __init__(self, cfg: Im2Flow2ActConfig):
        super().__init__()
        d, h = cfg.dim, cfg.dim // 2
        self.out_dim = POSE_DIM[cfg.representation]
        self.uv_dim = h // 2  # sin/cos features per image coordinate
        self.point_desc = nn.Sequential(nn.Linear(3, h), nn.GELU(), nn.Linear(h, h))
        self.vis_embed = nn.Embedding(2, d)
        self.state_cls = nn.Parameter(torch.zeros(1, 1, d))
        self.state_encoder = transformer_encoder(d, cfg.heads, 4 * d, 0.0, cfg.flow_depth)
        self.plan_cls = nn.Parameter(torch.zeros(1, 1, d))
        self.plan_pos = nn.Parameter(torch.randn(cfg.n_frames + 1, d) * 0.02)
        self.plan_encoder = transformer_encoder(d, cfg.heads, 4 * d, 0.0, cfg.plan_depth)
        self.plan_drop = nn.Dropout(cfg.plan_dropout)
        self.unet = ConditionalUnet1D(self.out_dim, 2 * d, cfg.unet_step_embed, tuple(cfg.unet_dims), kernel=5,
                                      n_groups=8)

    def encode(self, points0: torch.Tensor, visible: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
        """Initial 3-D points (B, K, 3), visibility (B, T, K), normalised tracks (B, T, K, 2) → (B, 2d)."""
        B, T, K = visible.shape
        desc = self.point_desc(points0).unsqueeze(1).expand(B, T, K, -1)
        tok = torch.cat([desc, sincos_embed(uv, self.uv_dim)], dim=-1) + self.vis_embed(visible.long())
        tok = tok.reshape(B * T, K, -1)
        state = self.state_encoder(torch.cat([self.state_cls.expand(B * T, -1, -1), tok], dim=1))[:, 0]
        state = state.reshape(B, T, -1)
        plan = self.plan_encoder(torch.cat([self.plan_cls.expand(B, -1, -1), state], dim=1) + self.plan_pos[: T + 1])
        return torch.cat([state[:, 0], self.plan_drop(plan[:, 0])], dim=-1)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.unet(x_t, t, cond)


@register_method("im2flow2act")
class Im2Flow2Act(CosmoH2GMethod):
    """Im2Flow2Act: a diffusion policy conditioned on the observed 2-D object flow (Table 2)."""

    config_class = Im2Flow2ActConfig
    preset_overrides = I2F_PRESETS
    default_overrides = {"single_stage": True, "stage2": "direct", "denoiser": "flow", "use_contact_map": False,
                         "prediction": "epsilon", "diffusion_steps": 50, "sampler": "ddim",
                         "sample_steps": 16}
    checkpoint_dir = Path(__file__).parent / "checkpoints"

    @staticmethod
    def build_sequence_model(cfg: Im2Flow2ActConfig) -> nn.Module:
        return FlowPolicy(cfg)

    def _stage2_arrays(self, inp: DemoInputs, rng: np.random.Generator, yaw: np.ndarray, start: np.ndarray,
                       end: np.ndarray, seq: np.ndarray | None = None,
                       key_noise: float | None = None) -> tuple[tuple[np.ndarray, ...], np.ndarray | None]:
        cfg: Im2Flow2ActConfig = self.config
        demo, o = inp.source, inp.origin_start
        ids = np.asarray(demo.object_track_ids)
        sub = subsample(rng, len(ids), cfg.n_track_points)
        frames = frame_indices(*inp.window, cfg.n_frames)
        uv = np.asarray(demo.object_tracks_2d, dtype=float)[frames][:, sub] / np.asarray(demo.camera_image_size, float)
        visible = np.asarray(demo.track_visibility, dtype=float)[frames][:, sub]
        points0 = (inp.object_start[ids[sub]] - o) * cfg.scale
        code = None if seq is None else encode_pose(seq, cfg.representation, o, cfg.scale)
        return (points0, visible, uv), code


__all__ = ["I2F_PRESETS", "FlowPolicy", "Im2Flow2Act", "Im2Flow2ActConfig"]
