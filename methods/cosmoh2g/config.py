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
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

from h2g_bench.learning.representations import REPRESENTATIONS
from h2g_bench.learning.samples import SCALE
from h2g_bench.registry import MethodConfig

STAGE2_STRATEGIES = ("ours", "direct")
# the sequence network: CosmoH2G's/DiT's transformer denoiser, Diffusion Policy's U-Net, ACT's CVAE,
# Track2Act's residual regressor, Im2Flow2Act's flow-conditioned U-Net
DENOISERS = ("transformer", "unet1d", "act", "residual", "flow")


@dataclass
class CosmoH2GConfig(MethodConfig):
    preset: str = "cpu"
    # -- ablations --------------------------------------------------------------------
    representation: str = "keypoints"
    use_contact_map: bool = True
    use_end_action: bool = True
    stage2: str = "ours"
    single_stage: bool = False  # no Stage I, no keyframe tokens: the paper's single-stage DiT (Table 3)
    denoiser: str = "transformer"  # or "unet1d" (Diffusion Policy) / "act" (ACT's CVAE); single-stage only
    prediction: str = "sample"  # what the denoiser predicts: x₀ ("sample", the paper's Eqs. 1–2) or "epsilon"
    # -- inputs -------------------------------------------------------------------------
    n_object_points: int = 256
    n_hand_points: int = 128  # Stage I hand surface
    seq_hand_points: int = 64  # Stage II, per hand frame (n_frames clouds per sample)
    n_frames: int = 12  # Stage II sequence length (the manipulation resampled by progress)
    scale: float = SCALE
    yaw_augment: bool = True  # rotate each training sample about the vertical axis
    keyframe_noise: float = 0.1  # Stage II conditioning noise on the start/end codes (×scale: 1 cm)
    # -- networks -----------------------------------------------------------------------
    dim: int = 128
    heads: int = 4
    depth_stage1: int = 4
    depth_stage2: int = 4
    planes: list[int] = field(default_factory=lambda: [32, 64, 128])
    blocks: list[int] = field(default_factory=lambda: [0, 1, 1])  # no attention at full resolution on a CPU
    knn: int = 16
    unet_dims: list[int] = field(default_factory=lambda: [64, 128, 256])  # denoiser="unet1d" only
    unet_step_embed: int = 128
    unet_hand_dim: int = 32  # per-frame hand feature width inside the U-Net's global condition
    # -- diffusion ----------------------------------------------------------------------
    diffusion_steps: int = 1000
    schedule: str = "cosine"
    sampler: str = "ddpm"
    sample_steps: int = 500
    clip: float = 8.0  # bound on x̂₀ in code units while sampling
    # -- training ----------------------------------------------------------------------
    steps_stage1: int = 3000
    steps_stage2: int = 2500
    batch_size: int = 16
    lr: float = 3e-4
    weight_decay: float = 0.0
    ema_decay: float = 0.995
    checkpoint_every: int = 500
    seed: int = 0
    # -- post-optimisation ---------------------------------------------------------------
    anchor_keyframes: bool = True  # spread the Stage I ↔ Stage II endpoint residual along the sequence

    def __post_init__(self) -> None:
        if self.representation not in REPRESENTATIONS:
            raise ValueError(f"representation must be one of {REPRESENTATIONS}, got {self.representation!r}")
        if self.stage2 not in STAGE2_STRATEGIES:
            raise ValueError(f"stage2 must be one of {STAGE2_STRATEGIES}, got {self.stage2!r}")
        if self.single_stage and self.stage2 != "direct":
            raise ValueError("single_stage generates the whole pose sequence: it needs stage2='direct'")
        if self.denoiser not in DENOISERS:
            raise ValueError(f"denoiser must be one of {DENOISERS}, got {self.denoiser!r}")
        if self.denoiser != "transformer" and not self.single_stage:
            raise ValueError(f"denoiser='{self.denoiser}' is a single-stage baseline: it needs single_stage=True")
        if self.denoiser in ("unet1d", "flow"):  # the U-Net halves the sequence len(unet_dims) - 1 times
            if self.n_frames % 2 ** (len(self.unet_dims) - 1):
                raise ValueError(f"n_frames ({self.n_frames}) must be divisible by {2 ** (len(self.unet_dims) - 1)}")
        if self.dim % self.heads:
            raise ValueError(f"dim ({self.dim}) must be divisible by heads ({self.heads})")
        if len(self.planes) != len(self.blocks):
            raise ValueError("planes and blocks must have the same length")
        self.planes, self.blocks, self.unet_dims = list(self.planes), list(self.blocks), list(self.unet_dims)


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


def make_config(preset: str = "cpu", config_class: type[CosmoH2GConfig] = CosmoH2GConfig,
                **overrides: Any) -> CosmoH2GConfig:
    """A preset with overrides; ``config_class`` is a subclass for methods with extra fields (ACT)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset '{preset}' (choose from {', '.join(PRESETS)})")
    known = {f.name for f in fields(config_class)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"unknown {config_class.__name__} field(s) {unknown}; known: {', '.join(sorted(known))}")
    return replace(config_class(), **{**PRESETS[preset], "preset": preset, **overrides})
