"""``track2act``: Track2Act retrained on our data as the paper's appendix describes (Table 2).

Track2Act (Bharadhwaj et al. 2024) predicts point tracks, turns them into an open-loop plan and
corrects that plan with a residual policy learned by behaviour cloning. The paper retrains it "using
3D flows of hands as input ... we replace its original 2D tracks with a 3D hand point sequence and
compute the initial action sequence via rule-based hand-pose retargeting". So here:

1. **Initial actions** ã: Phantom's rule-based retargeting of the observed hand keypoints
   (:func:`h2g_bench.methods.retarget.retarget_sequence`, the ``retarget`` method's own code),
   sampled over the manipulation window at the same ``n_frames`` phases as the hand sequence.
   The track predictor is not needed: the observed 3-D hand point sequence is the track input.
2. **Residual refinement** (:class:`ResidualRefiner`): a transformer over one token per initial
   action frame, one per hand frame (Point Transformer features of the observed hand surface) and
   the object token; it outputs a correction Δ per frame and the plan is ã + Δ in three-keypoint
   codes. Trained by behaviour cloning with L2 on the paired UMI gripper sequence (Track2Act's
   residual is regression BC; its architecture is not published, reference §1 suggests this one).
   The head is zero-initialised, so the untrained model reproduces the retargeted plan.

Adaptations, written down: the residual runs once on the whole chunk (the benchmark plans open
loop before execution, as every method here does) rather than closed loop per step; there is no
contact map (the paper: "none of the baselines takes a contact map as input"). The plan gets the
IK-feasibility step every executed plan gets and nothing else. Training reuses CosmoH2G's sample
pipeline, trainer and checkpoint code; the initial actions get the same yaw augmentation and 1 cm
conditioning noise as CosmoH2G's keyframe tokens.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from h2g_bench.learning.representations import POSE_DIM, encode_pose
from h2g_bench.learning.samples import DemoInputs, frame_indices, yaw_pose
from h2g_bench.learning.transformer import transformer_encoder
from h2g_bench.methods.cosmoh2g.config import CosmoH2GConfig
from h2g_bench.methods.cosmoh2g.method import CosmoH2GMethod
from h2g_bench.methods.cosmoh2g.model import PointObservation
from h2g_bench.methods.retarget import retarget_sequence
from h2g_bench.registry import register_method


def initial_actions(inp: DemoInputs, n_frames: int) -> np.ndarray:
    """Retargeted TCP poses (n_frames, 4, 4) at the phases of ``inp.hand_seq`` (computed once per input)."""
    key = f"track2act-initial-{n_frames}"
    if key not in inp.cache:
        P, _ = retarget_sequence(inp.source)
        inp.cache[key] = P[frame_indices(*inp.window, n_frames)]
    return inp.cache[key]


class ResidualRefiner(PointObservation):
    """[object, hand frames, initial-action frames] → ã + Δ, one code per frame."""

    def __init__(self, cfg: CosmoH2GConfig):
        super().__init__()
        d = cfg.dim
        self.init_encoders(cfg)
        self.out_dim = POSE_DIM[cfg.representation]
        self.prior_in = nn.Linear(self.out_dim, d)
        self.frame_pos = nn.Parameter(torch.randn(cfg.n_frames, d) * 0.02)
        self.token_type = nn.Parameter(torch.randn(3, d) * 0.02)  # object, hand frame, initial action
        self.encoder = transformer_encoder(d, cfg.heads, 4 * d, 0.1, cfg.depth_stage2)
        self.head = nn.Linear(d, self.out_dim)
        nn.init.zeros_(self.head.weight), nn.init.zeros_(self.head.bias)

    def encode(self, obj: torch.Tensor, contact: torch.Tensor, hand_seq: torch.Tensor,
               prior: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, M_o, 3), (B, M_o), (B, T, M_h, 3), initial codes (B, T, code) → (tokens, initial codes)."""
        T = hand_seq.shape[1]
        fo, fh = self.encode_object(obj, contact), self.encode_hand_frames(hand_seq)
        toks = torch.cat([(fo + self.token_type[0]).unsqueeze(1), fh + self.frame_pos[:T] + self.token_type[1],
                          self.prior_in(prior) + self.frame_pos[:T] + self.token_type[2]], dim=1)
        return toks, prior

    def forward(self, cond: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        toks, prior = cond
        T = prior.shape[1]
        return prior + self.head(self.encoder(toks)[:, -T:])


@register_method("track2act")
class Track2Act(CosmoH2GMethod):
    """Track2Act: retargeted initial actions + a residual refinement learned by BC (Table 2)."""

    default_overrides = {"single_stage": True, "stage2": "direct", "denoiser": "residual", "use_contact_map": False}
    checkpoint_dir = Path(__file__).parent / "checkpoints"

    @staticmethod
    def build_sequence_model(cfg: CosmoH2GConfig) -> nn.Module:
        return ResidualRefiner(cfg)

    def _stage2_arrays(self, inp: DemoInputs, rng: np.random.Generator, yaw: np.ndarray, start: np.ndarray,
                       end: np.ndarray, seq: np.ndarray | None = None,
                       key_noise: float | None = None) -> tuple[tuple[np.ndarray, ...], np.ndarray | None]:
        cfg: CosmoH2GConfig = self.config
        (X, C, Hs, _, _), code = super()._stage2_arrays(inp, rng, yaw, start, end, seq)
        o = inp.origin_start
        prior = encode_pose(yaw_pose(initial_actions(inp, cfg.n_frames), yaw, o), cfg.representation, o, cfg.scale)
        if key_noise is not None:
            prior = prior + key_noise * rng.standard_normal(prior.shape)
        return (X, C, Hs, prior), code

    def sequence_loss(self, cond: Any, target: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        return torch.mean((self.stage2(cond) - target) ** 2)

    def sequence_code(self, cond: Any, gen: torch.Generator, sampler: str | None, steps: int | None) -> np.ndarray:
        return self.stage2(cond)[0].double().numpy()


__all__ = ["ResidualRefiner", "Track2Act", "initial_actions"]
