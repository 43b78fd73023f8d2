"""``diffusion-policy``: the single-stage Diffusion Policy baseline (paper Table 3; reference §5).

Diffusion Policy's CNN variant — a ConditionalUnet1D over the whole gripper pose sequence with
FiLM conditioning on the observation (object points + contact map and the hand point sequence,
encoded by the same Point Transformer encoders as CosmoH2G), ε-prediction, 100 DDPM steps with the
squared-cosine schedule, sampled with all 100 steps. Like ``dit`` it generates position and
orientation together (three-keypoint codes, so Table 3 compares architectures, not action codes)
and gets only the IK-feasibility step every executed plan gets. It reuses CosmoH2G's data
pipeline, diffusion, trainer and checkpoint code; only the denoising network differs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from h2g_bench.methods.cosmoh2g.method import CosmoH2GMethod
from h2g_bench.registry import register_method

# DP's own sizes for its paper preset (down_dims 256/512/1024, step embedding 256, AdamW 1e-4, wd 1e-6)
DP_PRESETS: dict[str, dict[str, Any]] = {
    "cpu": {"weight_decay": 1e-6},
    "paper": {"unet_dims": [256, 512, 1024], "unet_step_embed": 256, "lr": 1e-4, "weight_decay": 1e-6},
    "tiny": {"unet_dims": [16, 32], "unet_step_embed": 16, "unet_hand_dim": 4},
}


@register_method("diffusion-policy")
class DiffusionPolicy(CosmoH2GMethod):
    """Single-stage Diffusion Policy baseline (ConditionalUnet1D, ε-prediction, DDPM-100) (Table 3)."""

    default_overrides = {"single_stage": True, "stage2": "direct", "denoiser": "unet1d", "prediction": "epsilon",
                         "diffusion_steps": 100, "sample_steps": 100}
    preset_overrides = DP_PRESETS
    checkpoint_dir = Path(__file__).parent / "checkpoints"


__all__ = ["DP_PRESETS", "DiffusionPolicy"]
