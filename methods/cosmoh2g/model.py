"""CosmoH2G's two denoising networks (paper Fig. 2).

Stage I (:class:`KeyframeDenoiser`): three tokens — object feature (points + optional contact-map
channel), hand feature, noisy action — through an adaLN-Zero transformer; predicts the clean
single-frame action. Used for the starting and for the terminal frame (the same weights).

Stage II (:class:`SequenceDenoiser`): one token per hand frame, one per noisy orientation frame,
the object token, and the start/terminal action tokens (the terminal one dropped in the
"no ending action" ablation, both in the single-stage DiT baseline); predicts the clean orientation
sequence (or, for the ``direct`` strategy, the full pose sequence). Each stage owns its encoders,
as in the paper.
"""

from __future__ import annotations

import torch
from torch import nn

from h2g_bench.learning.dit import FinalLayer, TokenDenoiser, zero_final
from h2g_bench.learning.point_transformer import PointTransformerEncoder
from h2g_bench.learning.representations import ORIENTATION_DIM, POSE_DIM
from h2g_bench.learning.unet1d import ConditionalUnet1D

from .config import CosmoH2GConfig


def point_encoder(cfg: CosmoH2GConfig, features: int) -> PointTransformerEncoder:
    return PointTransformerEncoder(in_features=features, planes=tuple(cfg.planes), blocks=tuple(cfg.blocks),
                                   out_dim=cfg.dim, k=cfg.knn)


class PointObservation(nn.Module):
    """The object encoder (points + optional contact-map channel) and the hand encoder every network
    of this family owns, with the two ways they are applied. Attribute names are part of the
    checkpoint format (``object_encoder.*``, ``hand_encoder.*``)."""

    def init_encoders(self, cfg: CosmoH2GConfig) -> None:
        self.use_contact = cfg.use_contact_map
        self.object_encoder = point_encoder(cfg, 1 if cfg.use_contact_map else 0)
        self.hand_encoder = point_encoder(cfg, 0)

    def encode_object(self, obj: torch.Tensor, contact: torch.Tensor) -> torch.Tensor:
        return self.object_encoder(obj, contact.unsqueeze(-1) if self.use_contact else None)

    def encode_hand_frames(self, hand_seq: torch.Tensor) -> torch.Tensor:
        """(B, T, M_h, 3) → (B, T, d): one feature per hand frame."""
        B, T = hand_seq.shape[:2]
        return self.hand_encoder(hand_seq.reshape(B * T, *hand_seq.shape[2:])).reshape(B, T, -1)


class KeyframeDenoiser(PointObservation):
    def __init__(self, cfg: CosmoH2GConfig):
        super().__init__()
        self.init_encoders(cfg)
        self.action_dim = POSE_DIM[cfg.representation]
        self.action_in = nn.Linear(self.action_dim, cfg.dim)
        self.token_type = nn.Parameter(torch.randn(3, cfg.dim) * 0.02)
        self.denoiser = TokenDenoiser(cfg.dim, cfg.depth_stage1, cfg.heads)
        self.action_out = zero_final(FinalLayer(cfg.dim, self.action_dim))

    def encode(self, obj: torch.Tensor, contact: torch.Tensor, hand: torch.Tensor) -> torch.Tensor:
        """(B, M_o, 3), (B, M_o), (B, M_h, 3) → condition tokens (B, 2, d)."""
        return torch.stack([self.encode_object(obj, contact), self.hand_encoder(hand)], dim=1) + self.token_type[:2]

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        a = self.action_in(x_t).unsqueeze(1) + self.token_type[2]
        h, c = self.denoiser(torch.cat([cond, a], dim=1), t)
        return self.action_out(h[:, -1], c)


class SequenceDenoiser(PointObservation):
    def __init__(self, cfg: CosmoH2GConfig):
        super().__init__()
        self.init_encoders(cfg)
        self.use_keys = not cfg.single_stage
        self.use_end = cfg.use_end_action and self.use_keys
        self.n_frames = cfg.n_frames
        key_dim = POSE_DIM[cfg.representation]
        self.out_dim = key_dim if cfg.stage2 == "direct" else ORIENTATION_DIM[cfg.representation]
        self.key_in = nn.Linear(key_dim, cfg.dim) if self.use_keys else None
        self.seq_in = nn.Linear(self.out_dim, cfg.dim)
        self.frame_pos = nn.Parameter(torch.randn(cfg.n_frames, cfg.dim) * 0.02)
        # token types: object, hand frame, start action, end action, noisy frame
        self.token_type = nn.Parameter(torch.randn(5, cfg.dim) * 0.02)
        self.denoiser = TokenDenoiser(cfg.dim, cfg.depth_stage2, cfg.heads)
        self.seq_out = zero_final(FinalLayer(cfg.dim, self.out_dim))

    def encode(self, obj: torch.Tensor, contact: torch.Tensor, hand_seq: torch.Tensor, start: torch.Tensor,
               end: torch.Tensor) -> torch.Tensor:
        """(B, M_o, 3), (B, M_o), (B, T, M_h, 3), (B, key), (B, key) → condition tokens (B, T + 2|3, d)."""
        T = hand_seq.shape[1]
        fo, fh = self.encode_object(obj, contact), self.encode_hand_frames(hand_seq)
        toks = [(fo + self.token_type[0]).unsqueeze(1), fh + self.frame_pos[:T] + self.token_type[1]]
        if self.use_keys:
            toks.append((self.key_in(start) + self.token_type[2]).unsqueeze(1))
        if self.use_end:
            toks.append((self.key_in(end) + self.token_type[3]).unsqueeze(1))
        return torch.cat(toks, dim=1)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        T = x_t.shape[1]
        s = self.seq_in(x_t) + self.frame_pos[:T] + self.token_type[4]
        h, c = self.denoiser(torch.cat([cond, s], dim=1), t)
        return self.seq_out(h[:, -T:], c)


class UnetSequenceDenoiser(PointObservation):
    """Diffusion Policy's single-stage network with the interface of :class:`SequenceDenoiser`.

    The observation (object feature with contact map, and one narrow feature per hand frame,
    flattened: DP's ``obs_as_global_cond``) conditions every residual block by FiLM; the keyframe
    arguments of :meth:`encode` are ignored (there is no Stage I).
    """

    def __init__(self, cfg: CosmoH2GConfig):
        super().__init__()
        self.init_encoders(cfg)
        self.out_dim = POSE_DIM[cfg.representation]
        self.hand_proj = nn.Linear(cfg.dim, cfg.unet_hand_dim)
        self.unet = ConditionalUnet1D(self.out_dim, cfg.dim + cfg.n_frames * cfg.unet_hand_dim, cfg.unet_step_embed,
                                      tuple(cfg.unet_dims), kernel=5, n_groups=8)

    def encode(self, obj: torch.Tensor, contact: torch.Tensor, hand_seq: torch.Tensor, start: torch.Tensor | None = None,
               end: torch.Tensor | None = None) -> torch.Tensor:
        fh = self.hand_proj(self.encode_hand_frames(hand_seq)).flatten(1)
        return torch.cat([self.encode_object(obj, contact), fh], dim=-1)

    def forward(self, x_t: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.unet(x_t, t, cond)
