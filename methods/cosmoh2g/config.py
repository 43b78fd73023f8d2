"""CosmoH2G configuration: the paper's sizes (``paper``, for a GPU) and a CPU size (``cpu``).

``paper`` follows "Implementation Details": d = 256, AdamW 1e-4, batch 32, 20,000 steps per
stage, 1000 diffusion steps with a cosine schedule, DDPM sampling with 500 steps. Point counts and
the transformer depth are not given in the paper; we use the reference's recommended encoder
(four stages up to 256 channels) and DiT-S-like depth 6.

``cpu`` keeps every mechanism and shrinks widths, point counts and steps so that both stages
train on the ``mini`` suite's train split in about a quarter of an hour on 2 cores (measured
numbers in docs/methods.md). Learning rate 3e-4 instead of 1e-4 because the step budget is 6× smaller.

Ablation switches (leaderboard Tables 4–6) are fields, so every variant trains and runs from the same
code: ``use_contact_map``, ``use_end_action``, ``representation`` and ``stage2``
("ours" = generated orientation + optimised position, "direct" = generated position + orientation).

The config is CosmoH2G's alone: the learned baselines have their own (``methods/<name>/config.py``).
The field groups it composes (trainer, sequence pipeline, attention, diffusion, point encoders)
are :mod:`h2g_bench.learning.config`'s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from h2g_bench.learning.config import AttentionConfig, DiffusionConfig, PointObservationConfig

STAGE2_STRATEGIES = ("ours", "direct")

PRESETS: dict[str, dict[str, Any]] = {
    "cpu": {},
    "paper": dict(n_object_points=1024, n_hand_points=778, seq_hand_points=256, n_frames=32, dim=256, heads=8,
                  depth_stage1=6, depth_stage2=6, planes=[32, 64, 128, 256], blocks=[1, 1, 2, 1], steps_stage1=20000,
                  steps_stage2=20000, batch_size=32, lr=1e-4, ema_decay=0.999, checkpoint_every=1000),
    # a seconds-long config for tests and smoke runs: every code path, no claim of quality
    "tiny": dict(n_object_points=64, n_hand_points=32, seq_hand_points=16, n_frames=6, dim=32, heads=2, depth_stage1=1,
                 depth_stage2=1, planes=[16, 32], blocks=[1, 1], knn=8, steps_stage1=60, steps_stage2=60,
                 batch_size=4, lr=1e-3, ema_decay=0.9, checkpoint_every=50, sample_steps=20),
}


@dataclass
class CosmoH2GConfig(PointObservationConfig, DiffusionConfig, AttentionConfig):
    # -- ablations (and representation, of the sequence pipeline) -------------------------
    use_contact_map: bool = True
    use_end_action: bool = True
    stage2: str = "ours"
    # -- inputs -------------------------------------------------------------------------
    n_hand_points: int = 128  # Stage I hand surface (seq_hand_points: Stage II, per hand frame)
    keyframe_noise: float = 0.1  # Stage II conditioning noise on the start/end codes (×scale: 1 cm)
    # -- networks -----------------------------------------------------------------------
    depth_stage1: int = 4
    depth_stage2: int = 4
    # -- training ----------------------------------------------------------------------
    steps_stage1: int = 3000
    steps_stage2: int = 2500
    # -- post-optimisation ---------------------------------------------------------------
    anchor_keyframes: bool = True  # spread the Stage I ↔ Stage II endpoint residual along the sequence
    # -- inference ------------------------------------------------------------------------
    # Stage I's two keyframes in one batched reverse run (the same noise draws as one after the other;
    # the batch-2 network rounds otherwise in the last bits, |Δcode| ~1e-7). On since the revision-4
    # rebuild (issue 21); a checkpoint's config.json may still say false, and is then sampled one by one.
    batch_keyframes: bool = True

    presets: ClassVar[dict[str, dict[str, Any]]] = PRESETS
    # the shared format of before issue 20: a CosmoH2G config was two-stage with the transformer
    legacy_switches: ClassVar[dict[str, Any]] = {"single_stage": False, "denoiser": "transformer"}

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.stage2 not in STAGE2_STRATEGIES:
            raise ValueError(f"stage2 must be one of {STAGE2_STRATEGIES}, got {self.stage2!r}")


def make_config(preset: str = "cpu", **overrides: Any) -> CosmoH2GConfig:
    """A CosmoH2G preset with overrides (an unknown preset or field is a ValueError)."""
    return CosmoH2GConfig.from_preset(preset, **overrides)
