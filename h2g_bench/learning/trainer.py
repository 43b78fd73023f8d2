"""The training loop every learned method shares: AdamW, EMA, progress bar, periodic checkpoints,
resume, a CSV log and a loss-curve PNG.

Batches are drawn by the caller's ``loss_fn(step, rng)`` with ``rng = default_rng([seed, step])``
and torch noise from a generator seeded the same way; what draws from torch's global generator
(dropout) continues from its saved state. So a resumed run continues with exactly the draws an
uninterrupted run would have made: same seed → same weights, interrupted or not.

The resume state holds tensors and plain containers only and is read with ``weights_only=True``:
a state file is scratch data that may come from anywhere (a shared folder, a copied run), and a
full unpickle would run whatever code it names.
"""

from __future__ import annotations

import copy
import csv
import io
import pickle
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from h2g_bench.data.io import atomic_write_bytes, atomic_write_text
from h2g_bench.registry import CheckpointError

# 2: + torch's global RNG state (dropout), everything loadable with weights_only=True. States of
# format 1 lack that RNG state, so resuming from one would not be exact: they are refused.
STATE_FORMAT = 2


@dataclass
class TrainResult:
    steps: int
    final_loss: float
    # wall time of the whole training, every run that a resume continued included: a report's
    # samples/s and the rebuild's timings must not credit a resumed run with its predecessors' steps
    seconds: float
    log: list[dict[str, float]]


def step_rngs(seed: int, step: int) -> tuple[np.random.Generator, torch.Generator]:
    g = torch.Generator()
    g.manual_seed(int(np.random.SeedSequence([seed, step, 7]).generate_state(1)[0]))
    return np.random.default_rng([seed, step]), g


def _save(obj: dict, path: Path) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    atomic_write_bytes(path, buf.getvalue())


def load_state(path: Path) -> dict[str, Any]:
    """A resume state written by :func:`train`, read without unpickling arbitrary objects.

    A file that holds anything but tensors and plain containers, is damaged, or has another
    :data:`STATE_FORMAT` is a :class:`CheckpointError` naming it and saying how to start over.
    """
    start_over = "delete it (or train with --no-resume) to start this network's training over"
    try:
        st = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as e:
        raise CheckpointError(f"{path}: not a resume state this h2g-bench reads safely ({e}); {start_over}") from e
    if not isinstance(st, dict) or st.get("format") != STATE_FORMAT:
        found = st.get("format", 1) if isinstance(st, dict) else type(st).__name__
        raise CheckpointError(f"{path}: resume state of format {found}, this h2g-bench writes {STATE_FORMAT} "
                              f"(an older one cannot resume exactly); {start_over}")
    return st


def train(module: nn.Module, loss_fn: Callable[[int, np.random.Generator, torch.Generator], torch.Tensor], *,
          steps: int, lr: float, seed: int, workdir: str | Path, name: str, weight_decay: float = 0.0,
          ema_decay: float = 0.999, checkpoint_every: int = 500, log_every: int = 25, resume: bool = True,
          progress: bool = True, grad_clip: float = 1.0) -> tuple[nn.Module, TrainResult]:
    """Train ``module`` for ``steps`` optimiser steps; returns (EMA copy of the module, result).

    ``workdir/<name>.state.pt`` holds everything needed to resume (weights, optimiser, EMA, step,
    log); it is written atomically every ``checkpoint_every`` steps and at the end.
    """
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    state_path = workdir / f"{name}.state.pt"
    torch.manual_seed(seed)
    opt = torch.optim.AdamW(module.parameters(), lr=lr, weight_decay=weight_decay)
    ema = copy.deepcopy(module).requires_grad_(False)
    step, log, before = 0, [], 0.0
    if resume and state_path.exists():
        st = load_state(state_path)
        module.load_state_dict(st["module"])
        ema.load_state_dict(st["ema"])
        opt.load_state_dict(st["opt"])
        torch.set_rng_state(st["torch_rng"])
        step, log = int(st["step"]), list(st["log"])
        # the earlier runs' training time (a state written before it was kept: its log's last time, the
        # time of its last run only)
        before = float(st.get("seconds", log[-1]["seconds"] if log else 0.0))

    def elapsed() -> float:
        return before + time.perf_counter() - t0

    def checkpoint() -> None:
        _save({"format": STATE_FORMAT, "module": module.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(),
               "torch_rng": torch.get_rng_state(), "step": step, "log": log, "seed": seed, "seconds": elapsed()},
              state_path)
        write_log(log, workdir / f"{name}.log.csv")

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, initial=step, desc=f"train {name}", unit="step", dynamic_ncols=True)
    # a run resumed at its end trains nothing: its final loss is the log's
    t0, running, last = time.perf_counter(), [], log[-1]["loss"] if log else float("nan")
    module.train()
    while step < steps:
        rng, gen = step_rngs(seed, step)
        loss = loss_fn(step, rng, gen)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if grad_clip:
            nn.utils.clip_grad_norm_(module.parameters(), grad_clip)
        opt.step()
        with torch.no_grad():
            d = min(ema_decay, (1 + step) / (10 + step))  # warm-up, as in the EMA of timm / DP
            for pe, pm in zip(ema.parameters(), module.parameters()):
                pe.mul_(d).add_(pm.detach(), alpha=1 - d)
        step += 1
        running.append(float(loss.detach()))
        if step % log_every == 0 or step == steps:
            last = float(np.mean(running))
            log.append({"step": step, "loss": last, "seconds": elapsed()})
            running = []
            if bar is not None:
                bar.set_postfix(loss=f"{last:.4f}")
        if bar is not None:
            bar.update(1)
        if step % checkpoint_every == 0 or step == steps:
            checkpoint()
    if bar is not None:
        bar.close()
    if not log or log[-1]["step"] != step:
        checkpoint()
    ema.eval()
    return ema, TrainResult(step, last if log else float("nan"), elapsed(), log)


def write_log(log: list[dict[str, float]], path: Path) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=["step", "loss", "seconds"])
    w.writeheader()
    for r in log:
        w.writerow({k: r.get(k) for k in ("step", "loss", "seconds")})
    atomic_write_text(path, buf.getvalue())


def plot_losses(logs: dict[str, list[dict[str, float]]], path: str | Path) -> None:
    """One loss curve per trained network (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, log in logs.items():
        if log:
            ax.plot([r["step"] for r in log], [r["loss"] for r in log], label=name)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("MSE (x₀)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
