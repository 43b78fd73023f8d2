"""A DiT-style token denoiser (Peebles & Xie 2023): adaLN-Zero blocks over a short token sequence.

Used by CosmoH2G's two stages and by the single-stage DiT baseline. Conditioning enters through
adaLN (``c`` = timestep embedding, plus an optional global vector); the condition *tokens* of the
paper (object, hand, start/terminal actions) are ordinary tokens in the sequence. Zero-initialised
modulation makes every block the identity at initialisation, which is what lets a deep denoiser
train stably from scratch on little data.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

MEMO_ENTRIES = 2048  # per module: DDPM-500 visits 500 steps; a few samplers' steps fit side by side


class ConditioningMemo:
    """What a module computed from the conditioning alone, kept for the next call with the same one.

    In a DiT the timestep embedding and every block's adaLN modulation depend only on the timestep (the
    condition tokens are in the sequence), and a sampler visits the same timesteps in every episode:
    DDPM-500 recomputed 7 of a step's 17 matrix products in every stage and episode, to get the same
    numbers again (memoised, a CosmoH2G plan takes 15 % less CPU; docs/results.md, "Speed").

    So in inference (no grad, eval mode) each module keeps its result per input: the embedding per
    timestep values, a modulation per embedding *object*. The memoised embedding is returned as that
    very tensor, so identity is the key, and the entry holds it, so its id cannot be reused. The stored
    values are what the same call computed the first time, so the outputs are the same bits.

    Each entry also records the weights' identity and in-place version (``Tensor._version`` rises with
    every optimiser step, EMA update and ``load_state_dict``), so a weight change is never answered from
    the memo. Copies and pickles of a module start empty. A modulation is memoised only for a memoised
    embedding (:meth:`anchored`): a conditioning with a global vector added is a new tensor at every
    call, which would never hit.
    """

    FLAG = "_h2g_memoised"  # set on the tensors a memo returns: they may key another module's memo

    def __init__(self) -> None:
        self.entries: dict[Any, tuple[Any, tuple[int, ...], Any]] = {}

    def __deepcopy__(self, memo: dict) -> ConditioningMemo:
        return ConditioningMemo()

    def __reduce__(self):
        return (ConditioningMemo, ())

    @classmethod
    def anchored(cls, c: torch.Tensor) -> bool:
        """Whether ``c`` came from a memo, and so is the same object for the same inputs."""
        return getattr(c, cls.FLAG, False)

    def per_conditioning(self, modulation: nn.Sequential, c: torch.Tensor, compute: Callable[[], Any]) -> Any:
        """``compute()`` of an adaLN ``modulation`` (SiLU, Linear) on ``c``: memoised per memoised ``c``,
        computed afresh for any other conditioning."""
        if not self.anchored(c):
            return compute()
        lin = modulation[1]
        return self.get(modulation, (lin.weight, lin.bias), id(c), c, compute)

    def get(self, module: nn.Module, params: tuple[torch.Tensor, ...], key: Any, anchor: Any,
            compute: Callable[[], Any]) -> Any:
        """``compute()``, or its earlier result for ``key`` (with ``anchor`` the object that must be the
        same, at the same version, or None) while ``params`` (what ``compute`` reads of ``module``'s
        weights) are the same tensors at the same versions."""
        if module.training or torch.is_grad_enabled():
            return compute()
        weights = tuple((id(p), p._version) for p in params)
        if anchor is not None and not anchor.is_inference():  # an in-place edit changes its version too
            weights += (anchor._version,)  # (an inference tensor has none, and no code edits one)
        hit = self.entries.get(key)
        if hit is not None and hit[0] is anchor and hit[1] == weights:
            return hit[2]
        out = compute()
        if isinstance(out, torch.Tensor):
            setattr(out, self.FLAG, True)
        if len(self.entries) >= MEMO_ENTRIES:
            self.entries.clear()
        self.entries[key] = (anchor, weights, out)
        return out


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """x (B, L, D) or (B, D); shift/scale (B, D)."""
    if x.dim() == 3:
        shift, scale = shift.unsqueeze(1), scale.unsqueeze(1)
    return x * (1 + scale) + shift


class TimestepEmbedder(nn.Module):
    """Sinusoidal(256; [cos, sin], max period 1e4) → Linear → SiLU → Linear."""

    def __init__(self, dim: int, freq_dim: int = 256):
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = nn.Sequential(nn.Linear(freq_dim, dim), nn.SiLU(), nn.Linear(dim, dim))
        self.memo = ConditioningMemo()

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        if self.training or torch.is_grad_enabled():
            return self._embed(t)
        values = t.numpy().tobytes() if t.device.type == "cpu" else tuple(t.tolist())
        key = (t.dtype, tuple(t.shape), t.device, values)
        a, b = self.mlp[0], self.mlp[2]
        return self.memo.get(self, (a.weight, a.bias, b.weight, b.bias), key, None, lambda: self._embed(t))

    def _embed(self, t: torch.Tensor) -> torch.Tensor:
        half = self.freq_dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
        args = t.float()[:, None] * freqs[None]
        return self.mlp(torch.cat([torch.cos(args), torch.sin(args)], dim=-1))


class DiTBlock(nn.Module):
    def __init__(self, dim: int, heads: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, dim))
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(dim, 6 * dim))
        self.memo = ConditioningMemo()
        # the submodules _inference reads, as a plain tuple (not registered again): nn.Module's attribute
        # and Sequential's index lookups cost more than the small kernels they lead to
        self._kernels = (self.attn, self.mlp[0], self.mlp[2], self.norm1.normalized_shape, self.norm1.eps)

    def modulation(self, c: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """adaLN's shift, 1 + scale and gate of the attention and of the MLP, each (B, 1, D): what
        ``modulate`` and the gates compute from ``c``, done once (and, in inference, memoised)."""
        s_msa, sc_msa, g_msa, s_mlp, sc_mlp, g_mlp = self.adaLN_modulation(c).chunk(6, dim=-1)
        return tuple(v.unsqueeze(1) for v in (s_msa, 1 + sc_msa, g_msa, s_mlp, 1 + sc_mlp, g_mlp))

    def forward(self, x: torch.Tensor, c: torch.Tensor, key_padding_mask: torch.Tensor | None = None) -> torch.Tensor:
        mod = self.memo.per_conditioning(self.adaLN_modulation, c, lambda: self.modulation(c))
        s_msa, a_msa, g_msa, s_mlp, a_mlp, g_mlp = mod
        if key_padding_mask is None and self._fast_path(x):
            return self._inference(x, mod)
        h = self.norm1(x) * a_msa + s_msa  # modulate(), with 1 + scale precomputed: the same operations
        h = self.attn(h, h, h, key_padding_mask=key_padding_mask, need_weights=False)[0]
        x = x + g_msa * h
        return x + g_mlp * self.mlp(self.norm2(x) * a_mlp + s_mlp)

    def _fast_path(self, x: torch.Tensor) -> bool:
        """Whether ``self.attn`` would take its fast path on ``x`` (its checks that can differ here; the
        module's own settings, batch_first, bias, one embedding size, are fixed by ``__init__``)."""
        attn = self._kernels[0]
        return (not self.training and not torch.is_grad_enabled() and x.dim() == 3 and attn.num_heads % 2 == 0
                and x.dtype == attn.in_proj_weight.dtype and torch.backends.mha.get_fastpath_enabled()
                and not torch.is_autocast_enabled() and not x.is_nested)

    def _inference(self, x: torch.Tensor, mod: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """:meth:`forward` without autograd, as the very kernels the modules call, without their Python.

        A sampler calls a block 1,000-2,000 times a plan on a batch of one, where ``nn.MultiheadAttention``
        spends longer deciding on its fast path (~20 checks) than the attention takes, and each module call
        adds its hooks' bookkeeping. In eval mode with grad off and no mask, that fast path is always
        ``torch._native_multi_head_attention`` with these arguments, and the norms, linears and GELU are
        ``F.layer_norm`` / ``F.linear`` / ``F.gelu`` of the modules' own weights: the same kernels on the same
        tensors, so the same bits (tests/test_learning.py checks it against the modules)."""
        s_msa, a_msa, g_msa, s_mlp, a_mlp, g_mlp = mod
        attn, fc1, fc2, shape, eps = self._kernels
        h = F.layer_norm(x, shape, None, None, eps) * a_msa + s_msa
        h = torch._native_multi_head_attention(h, h, h, attn.embed_dim, attn.num_heads, attn.in_proj_weight,
                                               attn.in_proj_bias, attn.out_proj.weight, attn.out_proj.bias,
                                               None, False, True, None)[0]
        x = x + g_msa * h
        h = F.linear(F.layer_norm(x, shape, None, None, eps) * a_mlp + s_mlp, fc1.weight, fc1.bias)
        return x + g_mlp * F.linear(F.gelu(h, approximate="tanh"), fc2.weight, fc2.bias)


class FinalLayer(nn.Module):
    def __init__(self, dim: int, out_dim: int):
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.adaLN_modulation = nn.Sequential(nn.SiLU(), nn.Linear(dim, 2 * dim))
        self.linear = nn.Linear(dim, out_dim)
        self.memo = ConditioningMemo()

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        mod = self.adaLN_modulation
        shift, scale = self.memo.per_conditioning(mod, c, lambda: mod(c).chunk(2, dim=-1))
        return self.linear(modulate(self.norm(x), shift, scale))


class TokenDenoiser(nn.Module):
    """adaLN-Zero transformer over tokens (B, L, D); returns the processed tokens (B, L, D)."""

    def __init__(self, dim: int, depth: int, heads: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.t_embed = TimestepEmbedder(dim)
        self.blocks = nn.ModuleList(DiTBlock(dim, heads, mlp_ratio) for _ in range(depth))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
        for lin in (self.t_embed.mlp[0], self.t_embed.mlp[2]):
            nn.init.normal_(lin.weight, std=0.02)
        for b in self.blocks:
            nn.init.zeros_(b.adaLN_modulation[-1].weight)
            nn.init.zeros_(b.adaLN_modulation[-1].bias)

    def forward(self, tokens: torch.Tensor, t: torch.Tensor, cond: torch.Tensor | None = None,
                key_padding_mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (tokens, c) so a :class:`FinalLayer` can use the same conditioning."""
        c = self.t_embed(t)
        if cond is not None:
            c = c + cond
        x = tokens
        for b in self.blocks:
            x = b(x, c, key_padding_mask)
        return x, c


def zero_final(layer: FinalLayer) -> FinalLayer:
    """adaLN-Zero: the final modulation and output start at zero (the model predicts 0 at init)."""
    nn.init.zeros_(layer.adaLN_modulation[-1].weight)
    nn.init.zeros_(layer.adaLN_modulation[-1].bias)
    nn.init.zeros_(layer.linear.weight)
    nn.init.zeros_(layer.linear.bias)
    return layer
