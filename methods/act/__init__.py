"""``act``: the single-stage ACT baseline (paper Table 3; reference §6) — a CVAE with a DETR-style
transformer that outputs the whole gripper pose sequence as one action chunk.

Adapted to the benchmark (reference §6 [A]): the image tokens become point tokens — the object
feature (points + contact map) and one feature per hand frame, from the same Point Transformer
encoders as CosmoH2G; there is no robot state (``qpos``) because the plan is made once, before
execution, from the demonstration alone. The chunk is the whole manipulation (``n_frames`` frames,
three-keypoint codes), so temporal ensembling has nothing to combine and is not used. Training:
L1 on the chunk + ``kl_weight`` · KL (ACT's 10); the CVAE encoder sees [CLS, object, actions] and is
dropped at test time, where z = 0. Decoder outputs are read from the last layer (the original reads
the first — a known quirk, issues tonyzhaozh/act#10, #25, #52).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from h2g_bench.learning.representations import POSE_DIM
from h2g_bench.learning.transformer import sinusoid_table, transformer_encoder
from h2g_bench.methods.cosmoh2g.config import CosmoH2GConfig
from h2g_bench.methods.cosmoh2g.method import CosmoH2GMethod
from h2g_bench.methods.cosmoh2g.model import PointObservation
from h2g_bench.registry import register_method


@dataclass
class ACTConfig(CosmoH2GConfig):
    act_enc_layers: int = 2  # ACT: 4 (CVAE encoder and transformer encoder)
    act_dec_layers: int = 3  # ACT: 7
    act_ff: int = 512  # ACT: 3200
    act_latent: int = 32
    act_kl_weight: float = 10.0
    act_dropout: float = 0.1


# ACT's own sizes for its paper preset (hidden 512, 8 heads, 4 encoder / 7 decoder layers, feed-forward 3200,
# AdamW 1e-5 with weight decay 1e-4); the CPU preset keeps CosmoH2G's width and the small stacks above
ACT_PRESETS: dict[str, dict[str, Any]] = {
    "paper": {"dim": 512, "heads": 8, "act_enc_layers": 4, "act_dec_layers": 7, "act_ff": 3200, "lr": 1e-5,
              "weight_decay": 1e-4},
    "tiny": {"act_enc_layers": 1, "act_dec_layers": 1, "act_ff": 64, "act_latent": 8},
}


class ACTSequenceModel(PointObservation):
    def __init__(self, cfg: ACTConfig):
        super().__init__()
        d, T = cfg.dim, cfg.n_frames
        self.init_encoders(cfg)
        self.n_frames, self.latent = T, cfg.act_latent
        self.out_dim = POSE_DIM[cfg.representation]

        def enc(n):
            return transformer_encoder(d, cfg.heads, cfg.act_ff, cfg.act_dropout, n)

        # CVAE encoder (training only): [CLS, object, a_1..a_T] → (μ, log σ²)
        self.cls = nn.Parameter(torch.zeros(1, 1, d))
        self.action_in = nn.Linear(self.out_dim, d)
        self.register_buffer("vae_pos", sinusoid_table(T + 2, d), persistent=False)
        self.vae_encoder = enc(cfg.act_enc_layers)
        self.to_latent = nn.Linear(d, 2 * cfg.act_latent)
        # policy: encoder over [z, object, hand frames], decoder with T learned queries
        self.z_in = nn.Linear(cfg.act_latent, d)
        self.src_pos = nn.Parameter(torch.randn(T + 2, d) * 0.02)
        self.encoder = enc(cfg.act_enc_layers)
        self.queries = nn.Parameter(torch.randn(T, d) * 0.02)
        self.decoder = nn.TransformerDecoder(nn.TransformerDecoderLayer(d, cfg.heads, cfg.act_ff, cfg.act_dropout,
                                                                        batch_first=True), cfg.act_dec_layers)
        self.head = nn.Linear(d, self.out_dim)

    def encode(self, obj, contact, hand_seq, start=None, end=None) -> torch.Tensor:
        """Observation tokens (B, 1 + T, d): the object, then one per hand frame."""
        return torch.cat([self.encode_object(obj, contact).unsqueeze(1), self.encode_hand_frames(hand_seq)], dim=1)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor | None = None):
        """→ (chunk (B, T, out), μ, log σ²); without ``actions`` z = 0 (test time) and μ = log σ² = None."""
        B = obs.shape[0]
        if actions is not None:
            toks = torch.cat([self.cls.expand(B, -1, -1), obs[:, :1], self.action_in(actions)], dim=1)
            h = self.vae_encoder(toks + self.vae_pos[: toks.shape[1]])
            mu, logvar = self.to_latent(h[:, 0]).chunk(2, dim=-1)
            z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        else:
            mu = logvar = None
            z = torch.zeros(B, self.latent)
        src = torch.cat([self.z_in(z).unsqueeze(1), obs], dim=1)
        memory = self.encoder(src + self.src_pos[: src.shape[1]])
        out = self.decoder(self.queries.expand(B, -1, -1), memory)
        return self.head(out), mu, logvar


@register_method("act")
class ACT(CosmoH2GMethod):
    """Single-stage ACT baseline: CVAE + transformer, the whole pose sequence as one chunk (Table 3)."""

    config_class = ACTConfig
    preset_overrides = ACT_PRESETS
    default_overrides = {"single_stage": True, "stage2": "direct", "denoiser": "act"}
    checkpoint_dir = Path(__file__).parent / "checkpoints"

    @staticmethod
    def build_sequence_model(cfg: ACTConfig) -> nn.Module:
        return ACTSequenceModel(cfg)

    def sequence_loss(self, cond: torch.Tensor, target: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        pred, mu, logvar = self.stage2(cond, target)
        kl = torch.mean(torch.sum(-0.5 * (1 + logvar - mu**2 - logvar.exp()), dim=-1))
        return torch.mean(torch.abs(pred - target)) + self.config.act_kl_weight * kl

    def sequence_code(self, cond, gen, sampler, steps) -> np.ndarray:
        return self.stage2(cond)[0][0].double().numpy()


__all__ = ["ACT", "ACTConfig", "ACTSequenceModel", "ACT_PRESETS"]
