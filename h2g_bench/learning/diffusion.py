"""Gaussian diffusion for small action vectors: noise schedules, the training corruption and two samplers.

CosmoH2G's model predicts the clean sample x₀ (the paper's Eqs. 1–2 are MSE on x₀, not on the
noise); Diffusion Policy's predicts the noise ε (``prediction="epsilon"``). Sampling is either
ancestral DDPM on a respaced subset of the training steps (the paper's "DDPM with 500 steps" of a
1000-step model, as improved-DDPM respacing does) or deterministic DDIM (η = 0) on far fewer
steps: the fast option. Both draw every random number
from a ``torch.Generator`` the caller seeds, so a plan is reproducible from the runner's seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

SCHEDULES = ("cosine", "linear")
SAMPLERS = ("ddpm", "ddim")
PREDICTIONS = ("sample", "epsilon")


def alphas_cumprod(num_steps: int, schedule: str = "cosine") -> np.ndarray:
    """ᾱ_t for t = 0…T−1. Cosine: Nichol & Dhariwal (2021), s = 0.008, β clipped at 0.999."""
    if schedule == "cosine":
        s = 0.008
        x = np.linspace(0, num_steps, num_steps + 1, dtype=np.float64)
        f = np.cos(((x / num_steps) + s) / (1 + s) * math.pi / 2) ** 2
        betas = np.clip(1 - f[1:] / f[:-1], 0.0, 0.999)
    elif schedule == "linear":
        scale = 1000 / num_steps
        betas = np.linspace(scale * 1e-4, scale * 0.02, num_steps, dtype=np.float64)
    else:
        raise ValueError(f"unknown noise schedule '{schedule}' (choose from {SCHEDULES})")
    return np.cumprod(1.0 - betas)


class Diffusion:
    """Diffusion with ``num_steps`` training steps; the model predicts x₀ or ε."""

    def __init__(self, num_steps: int = 1000, schedule: str = "cosine", prediction: str = "sample"):
        if prediction not in PREDICTIONS:
            raise ValueError(f"unknown prediction type '{prediction}' (choose from {PREDICTIONS})")
        self.prediction = prediction
        self.num_steps = int(num_steps)
        self.schedule = schedule
        self.abar = alphas_cumprod(self.num_steps, schedule)
        self._abar_t = torch.tensor(self.abar, dtype=torch.float32)

    # -- training -----------------------------------------------------------------------
    def sample_timesteps(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        return torch.randint(0, self.num_steps, (batch,), generator=generator)

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        a = self._abar_t[t].view(-1, *([1] * (x0.dim() - 1)))
        return a.sqrt() * x0 + (1 - a).sqrt() * noise

    def loss(self, model: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], x0: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """MSE of the model's prediction (x₀ or ε) at a uniformly drawn step."""
        t = self.sample_timesteps(len(x0), generator)
        noise = torch.randn(x0.shape, generator=generator)
        pred = model(self.q_sample(x0, t, noise), t)
        target = x0 if self.prediction == "sample" else noise
        if pred.shape != target.shape:  # a silent broadcast here would train on the wrong pairs
            raise RuntimeError(f"denoiser output {tuple(pred.shape)} does not match the target {tuple(target.shape)}")
        return torch.mean((pred - target) ** 2)

    # -- sampling -----------------------------------------------------------------------
    def timesteps(self, steps: int) -> np.ndarray:
        """The respaced, decreasing subset of training steps a sampler visits."""
        steps = int(min(max(steps, 1), self.num_steps))
        return np.unique(np.round(np.linspace(0, self.num_steps - 1, steps)).astype(int))[::-1]

    def draw_noise(self, shape: tuple[int, ...], *, sampler: str, steps: int,
                   generator: torch.Generator | None = None) -> list[torch.Tensor]:
        """Every Gaussian draw one reverse run of ``shape`` makes, in :meth:`sample`'s order: x_T, then
        one per ancestral DDPM step but the last (DDIM draws only x_T)."""
        if sampler not in SAMPLERS:
            raise ValueError(f"unknown sampler '{sampler}' (choose from {SAMPLERS})")
        n = 1 + (len(self.timesteps(steps)) - 1 if sampler == "ddpm" else 0)
        return [torch.randn(shape, generator=generator) for _ in range(n)]

    @torch.inference_mode()
    def sample_many(self, model: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], shape: tuple[int, ...],
                    n: int, *, sampler: str = "ddpm", steps: int = 500, generator: torch.Generator | None = None,
                    clip: float | None = None) -> torch.Tensor:
        """``n`` runs of :meth:`sample` of ``shape`` as one batched run (``n * shape[0]`` rows, run ``k``'s
        rows ``k * shape[0]`` on): each run's noise is drawn with the very calls ``n`` consecutive
        ``sample`` calls would make, so only the network's batched arithmetic differs (last bits; a
        small network spends most of a step in per-call overhead, hence the batch)."""
        draws = [self.draw_noise(shape, sampler=sampler, steps=steps, generator=generator) for _ in range(n)]
        noise = [torch.cat([d[i] for d in draws]) for i in range(len(draws[0]))]
        return self.sample(model, (n * shape[0], *shape[1:]), sampler=sampler, steps=steps, clip=clip, noise=noise)

    @torch.inference_mode()
    def sample(self, model: Callable[[torch.Tensor, torch.Tensor], torch.Tensor], shape: tuple[int, ...], *,
               sampler: str = "ddpm", steps: int = 500, generator: torch.Generator | None = None,
               clip: float | None = None, noise: list[torch.Tensor] | None = None) -> torch.Tensor:
        """Run the reverse process; ``model(x_t, t)`` → x̂₀ or ε̂. ``clip`` bounds x̂₀ (data units).
        ``noise``: the run's draws (:meth:`draw_noise`) instead of drawing them from ``generator``; the
        model never draws from it, so drawing them all first gives the same numbers as drawing each in turn."""
        if noise is None:
            noise = self.draw_noise(shape, sampler=sampler, steps=steps, generator=generator)
        ts = self.timesteps(steps)
        x = noise[0]
        for i, t in enumerate(ts):
            a_t = float(self.abar[t])
            a_prev = float(self.abar[ts[i + 1]]) if i + 1 < len(ts) else 1.0
            tt = torch.full((shape[0],), int(t), dtype=torch.long)
            out = model(x, tt)
            x0 = out if self.prediction == "sample" else (x - math.sqrt(1 - a_t) * out) / math.sqrt(a_t)
            if clip is not None:
                x0 = x0.clamp(-clip, clip)
            if sampler == "ddim":
                eps = (x - math.sqrt(a_t) * x0) / math.sqrt(max(1 - a_t, 1e-12))
                x = math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps
                continue
            # ancestral DDPM step on the respaced chain: β_t' = 1 − ᾱ_t / ᾱ_prev
            beta = 1 - a_t / a_prev
            c0 = math.sqrt(a_prev) * beta / (1 - a_t)
            ct = math.sqrt(1 - beta) * (1 - a_prev) / (1 - a_t)
            mean = c0 * x0 + ct * x
            if i + 1 < len(ts):
                var = beta * (1 - a_prev) / (1 - a_t)
                x = mean + math.sqrt(max(var, 0.0)) * noise[i + 1]
            else:
                x = mean
        return x
