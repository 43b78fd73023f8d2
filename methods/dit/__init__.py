"""``dit``: the single-stage Denoising Transformer baseline (paper Table 3, "Single-Stage").

It generates the whole gripper pose sequence (position and orientation, three-keypoint codes)
from the object points (+ contact map) and the hand point sequence in one diffusion model — no
keyframe stage, no position post-optimisation; only the IK-feasibility step every executed plan
gets. It is CosmoH2G's Stage II network with the keyframe tokens removed, so it shares the
encoders, the adaLN-Zero denoiser, the diffusion, the data pipeline and the trainer with CosmoH2G
instead of copying them (reference §7 [A]: tokens = action steps, conditioning by tokens).
"""

from __future__ import annotations

from pathlib import Path

from h2g_bench.methods.cosmoh2g.method import CosmoH2GMethod
from h2g_bench.registry import register_method


@register_method("dit")
class DiT(CosmoH2GMethod):
    """Single-stage DiT baseline: the whole pose sequence from object and hand points (Table 3)."""

    default_overrides = {"single_stage": True, "stage2": "direct"}
    checkpoint_dir = Path(__file__).parent / "checkpoints"


__all__ = ["DiT"]
