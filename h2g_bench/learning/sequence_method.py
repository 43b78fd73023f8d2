"""The generic parts of a learned method that generates the manipulation's gripper pose sequence
from a demonstration — none of them is CosmoH2G's.

- :class:`SequenceMethod`: config from the method's own presets, networks built under the config's
  seed, the checkpoint hooks (``nets``), the training loop call per network (shared trainer, EMA,
  per-network log, loss curve, the ``train`` report in the provenance), the per-batch sample loop
  around a method's ``sample_arrays``, and the two ends of a plan (inputs and generator; resampled
  poses → :func:`~h2g_bench.methods.common.position.finalize_plan`).
- :class:`DiffusionMethod`: the sequence network is a denoiser of
  :class:`~h2g_bench.learning.diffusion.Diffusion`; ``sampler`` and ``sample_steps`` are its
  inference settings.
- :class:`SingleStageMethod`: one network generates the whole pose sequence (position and
  orientation, in ``representation`` codes) from the demonstration, and the plan is that sequence
  over the manipulation window. Its default inputs are the object points with the contact map and
  the hand point sequence (:func:`~h2g_bench.learning.samples.point_observation`).

The learned baselines are single-stage methods; CosmoH2G composes :class:`DiffusionMethod` with its
own Stage I and position pipeline. A method's network is ``self.model``; its checkpoint key is
``stage2`` (:data:`MODEL_KEY`), which is also the name of its training log.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from h2g_bench.data.schema import Demo, Episode
from h2g_bench.learning.checkpoint import LearnedMethod
from h2g_bench.learning.config import SequenceConfig
from h2g_bench.learning.diffusion import Diffusion
from h2g_bench.learning.representations import POSE_DIM, decode_pose, encode_pose
from h2g_bench.learning.samples import (
    DemoInputs,
    GripperTargets,
    SampleBank,
    demo_inputs,
    point_observation,
    resample_poses,
    yaw_pose,
)
from h2g_bench.learning.trainer import plot_losses, train
from h2g_bench.methods.common.position import finalize_plan
from h2g_bench.plan import GripperPlan, PlanError

# The checkpoint key (and log name) of a method's sequence network, and the number of its training
# stream (the trainer is seeded with config.seed + MODEL_STREAM). Both date from when the baselines
# were CosmoH2G's Stage II; they are kept because the shipped weights were stored and trained so.
MODEL_KEY = "stage2"
MODEL_STREAM = 2

LossFn = Callable[[int, np.random.Generator, torch.Generator], torch.Tensor]
Arrays = tuple[tuple[Any, ...], np.ndarray | None]  # (the arguments of the network's encode, the target code)
# one training sample: (inputs, rng, yaw, paired targets) -> Arrays
Sampler = Callable[[DemoInputs, np.random.Generator, np.ndarray, GripperTargets], Arrays]


def as_tensor(x: Any) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=torch.float32)


@dataclass(frozen=True)
class NetworkTraining:
    """One network's training run: ``attr`` is the method attribute holding the network, ``name``
    its checkpoint key and log name, ``stream`` its seed offset, ``loss`` the batch loss."""

    attr: str
    name: str
    stream: int
    steps: int
    loss: LossFn


class SequenceMethod(LearnedMethod):
    """Base of the learned methods that generate a gripper pose sequence (see the module doc).

    A subclass sets ``config_class`` (a :class:`~h2g_bench.learning.config.SequenceConfig` with its
    own presets) and ``model_class`` (built from the config; or overrides ``build_model``), and
    implements ``sequence_loss`` and ``sequence_code``. Its shipped checkpoints are in the
    ``checkpoints/`` folder beside the module that defines it, unless it sets ``checkpoint_dir``.
    """

    config_class: ClassVar[type[SequenceConfig]] = SequenceConfig
    model_class: ClassVar[type[nn.Module]]  # constructed with the config
    model: nn.Module

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        source = getattr(sys.modules.get(cls.__module__), "__file__", None)
        if "checkpoint_dir" not in cls.__dict__ and cls.__module__ != __name__ and source:  # not the bases here
            cls.checkpoint_dir = Path(source).parent / "checkpoints"

    def __init__(self, config: SequenceConfig | None = None):
        super().__init__(config)
        torch.manual_seed(self.config.seed)
        self.build()

    @classmethod
    def make_config(cls, preset: str = "cpu", **overrides: Any) -> SequenceConfig:
        """A preset (``cpu``, ``paper``, ``tiny``) of the method's config with its variant's switches."""
        return cls.config_class.from_preset(preset, **{**cls.default_overrides, **overrides})

    def build(self) -> None:
        """Create the networks; the order of creation fixes their initial weights for a seed."""
        self.model = self.build_model().eval()

    def build_model(self) -> nn.Module:
        """The sequence network, from ``self.config``."""
        return self.model_class(self.config)

    def nets(self) -> dict[str, nn.Module]:
        return {MODEL_KEY: self.model}

    # ================================================================== hooks
    def sequence_loss(self, cond: Any, target: torch.Tensor, gen: torch.Generator) -> torch.Tensor:  # pragma: no cover
        """Training loss of the sequence network on a batch of encoded conditions and codes (B, T, code)."""
        raise NotImplementedError

    def sequence_code(self, cond: Any, gen: torch.Generator, sampler: str | None,
                      steps: int | None) -> np.ndarray:  # pragma: no cover
        """One generated code sequence (T, code) for a single encoded condition."""
        raise NotImplementedError

    def pose_codes(self, P: np.ndarray, yaw: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """Poses (..., 4, 4), rotated by ``yaw`` about ``origin``, as normalised codes."""
        cfg = self.config
        return encode_pose(yaw_pose(P, yaw, origin), cfg.representation, origin, cfg.scale)

    # ================================================================== training
    def model_training(self, bank: SampleBank, steps: int, sample: Sampler) -> NetworkTraining:
        """The sequence network's run: each batch ``batch_size`` random episodes of ``bank``, each
        with a random yaw (when ``yaw_augment``) and its arrays from ``sample``."""
        cfg = self.config

        def loss(step: int, rng: np.random.Generator, gen: torch.Generator) -> torch.Tensor:
            args, codes = [], []
            for i in rng.integers(len(bank), size=cfg.batch_size):
                a, c = sample(bank.inputs[i], rng, bank.random_yaw(rng, cfg.yaw_augment), bank.targets[i])
                args.append(a), codes.append(c)
            return self.sequence_loss(self.model.encode(*(as_tensor(col) for col in zip(*args))), as_tensor(codes), gen)

        return NetworkTraining("model", MODEL_KEY, MODEL_STREAM, steps, loss)

    def train_networks(self, runs: list[NetworkTraining], n_episodes: int, *, workdir: str | Path | None,
                       resume: bool, progress: bool, provenance: dict[str, Any] | None,
                       reused: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
        """Train each run with the shared trainer (its EMA copy replaces the network), write the loss
        curve, record the report (and the networks ``reused`` from elsewhere) in the provenance."""
        cfg = self.config
        workdir = Path(workdir) if workdir is not None else Path(".cache") / "train" / self.name
        # the thread count is part of what reproduces the weights: a reduction split over other threads rounds otherwise
        report: dict[str, Any] = {"train_episodes": n_episodes, "torch_threads": torch.get_num_threads(), "stages": {}}
        logs = {}
        for run in runs:
            ema, res = train(getattr(self, run.attr), run.loss, steps=run.steps, lr=cfg.lr, seed=cfg.seed + run.stream,
                             workdir=workdir, name=run.name, weight_decay=cfg.weight_decay, ema_decay=cfg.ema_decay,
                             checkpoint_every=cfg.checkpoint_every, resume=resume, progress=progress)
            setattr(self, run.attr, ema)
            logs[run.name] = res.log
            report["stages"][run.name] = {
                "steps": res.steps, "final_loss": res.final_loss, "seconds": round(res.seconds, 1),
                "samples_per_s": round(cfg.batch_size * max(res.steps, 1) / max(res.seconds, 1e-9), 2)}
        if logs:
            plot_losses(logs, workdir / "loss.png")
        report["stages"].update(reused or {})
        self.provenance = {**(provenance or {}), "train": report}
        self.trained()
        return report

    # ================================================================== planning
    def plan_inputs(self, demo: Demo, rng: np.random.Generator) -> tuple[DemoInputs, torch.Generator]:
        """The demonstration's inputs and the torch generator of this plan (seeded from ``rng``)."""
        inp = demo_inputs(demo, self.config.n_frames)
        g0, g1 = inp.window
        if g1 - g0 + 1 < 2:
            raise PlanError(f"manipulation window has {g1 - g0 + 1} frame(s)")
        gen = torch.Generator()
        gen.manual_seed(int(rng.integers(2**62)))
        return inp, gen

    def window_poses(self, seq: np.ndarray, inp: DemoInputs) -> np.ndarray:
        """A sequence (n_frames, ...) at normalised progress → one entry per hand frame of the window."""
        g0, g1 = inp.window
        return resample_poses(seq, np.linspace(0, 1, self.config.n_frames), np.linspace(0, 1, g1 - g0 + 1))

    @staticmethod
    def finish_plan(P: np.ndarray, inp: DemoInputs, rng: np.random.Generator, t0: float, t_net: float) -> GripperPlan:
        """Poses over the window → the executed plan (IK feasibility), with its timings."""
        plan = finalize_plan(P, inp.timestamps, rng, info={"plan_seconds_networks": round(t_net, 3)})
        plan.info["plan_seconds"] = round(time.perf_counter() - t0, 3)
        return plan


class DiffusionMethod(SequenceMethod):
    """A sequence method whose networks are conditional denoisers ``net(x_t, t, cond)``."""

    inference_settings = ("sampler", "sample_steps")  # how the trained denoiser is sampled, not what it is
    diffusion: Diffusion

    def build(self) -> None:
        super().build()
        cfg = self.config
        self.diffusion = Diffusion(cfg.diffusion_steps, cfg.schedule, cfg.prediction)

    def denoising_loss(self, net: nn.Module, cond: Any, x0: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        return self.diffusion.loss(lambda x_t, t: net(x_t, t, cond), x0, gen)

    def denoise(self, net: nn.Module, cond: Any, shape: tuple[int, ...], gen: torch.Generator, sampler: str | None,
                steps: int | None) -> np.ndarray:
        """One sample of ``shape`` (batch 1), with the config's sampler and steps unless given."""
        cfg = self.config
        x = self.diffusion.sample(lambda x_t, t: net(x_t, t, cond), shape, sampler=sampler or cfg.sampler,
                                  steps=steps or cfg.sample_steps, generator=gen, clip=cfg.clip)
        return x[0].double().numpy()

    def denoise_many(self, net: nn.Module, cond: Any, shape: tuple[int, ...], gen: torch.Generator,
                     sampler: str | None, steps: int | None) -> list[np.ndarray]:
        """:meth:`denoise` for each row of a batched ``cond`` (``len(cond)`` samples of ``shape``) in one
        batched reverse run, each with the noise its own ``denoise`` call, in row order, would draw."""
        cfg = self.config
        x = self.diffusion.sample_many(lambda x_t, t: net(x_t, t, cond), shape, len(cond),
                                       sampler=sampler or cfg.sampler, steps=steps or cfg.sample_steps,
                                       generator=gen, clip=cfg.clip)
        return [row.double().numpy() for row in x]

    def sequence_loss(self, cond: Any, target: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        return self.denoising_loss(self.model, cond, target, gen)

    def sequence_code(self, cond: Any, gen: torch.Generator, sampler: str | None, steps: int | None) -> np.ndarray:
        return self.denoise(self.model, cond, (1, self.config.n_frames, self.model.out_dim), gen, sampler, steps)


class SingleStageMethod(SequenceMethod):
    """One network generates the whole pose sequence; the plan is that sequence over the window."""

    def fit(self, train_episodes: list[Episode], *, config: Any = None, progress: bool = True,
            workdir: str | Path | None = None, resume: bool = True,
            provenance: dict[str, Any] | None = None) -> dict[str, Any]:
        """Train the network on paired episodes; resumable from ``workdir``."""
        bank = SampleBank(list(train_episodes), self.config.n_frames)
        run = self.model_training(bank, self.config.steps, self.sample_arrays)
        return self.train_networks([run], len(bank), workdir=workdir, resume=resume, progress=progress,
                                   provenance=provenance)

    def sample_arrays(self, inp: DemoInputs, rng: np.random.Generator, yaw: np.ndarray,
                      target: GripperTargets | None = None) -> Arrays:
        """One sample of the network: the arguments of its ``encode`` (numpy, unbatched) and, in
        training (``target`` given), the target codes (n_frames, code) of the paired gripper sequence.

        The default is what the point-cloud baselines see: the object points with the start contact
        map and the hand sequence. A method whose network sees other inputs (Track2Act's initial
        actions, Im2Flow2Act's object flow) overrides it and keeps the contract.

        In training, the default also draws the noise of two keyframe codes that no network sees:
        ``dit``, ``diffusion-policy`` and ``act`` were trained when they were CosmoH2G's Stage II
        without keyframe tokens, whose samples drew it. The draw is kept (nothing else comes of it)
        so that retraining them reproduces their shipped weights.
        """
        cfg = self.config
        X, C, Hs = point_observation(inp, rng, yaw, cfg.n_object_points, cfg.seq_hand_points, cfg.scale)
        if target is None:
            return (X, C, Hs), None
        code = self.pose_codes(target.seq, yaw, inp.origin_start)
        for _ in range(2):  # the unused keyframe-code noise (see above)
            rng.standard_normal(POSE_DIM[cfg.representation])
        return (X, C, Hs), code

    @torch.inference_mode()
    def sequence(self, inp: DemoInputs, rng: np.random.Generator, gen: torch.Generator, sampler: str | None = None,
                 steps: int | None = None) -> np.ndarray:
        """The generated world TCP poses (n_frames, 4, 4) for a demonstration's inputs."""
        cfg = self.config
        args, _ = self.sample_arrays(inp, rng, np.eye(3))
        cond = self.model.encode(*(as_tensor(a)[None] for a in args))
        return decode_pose(self.sequence_code(cond, gen, sampler, steps), cfg.representation, inp.origin_start, cfg.scale)

    def plan(self, demo: Demo, *, rng: np.random.Generator, sampler: str | None = None,
             steps: int | None = None) -> GripperPlan:
        """``sampler`` and ``steps`` choose how a diffusion method samples (others ignore them)."""
        t0 = time.perf_counter()
        inp, gen = self.plan_inputs(demo, rng)
        seq = self.sequence(inp, rng, gen, sampler, steps)
        return self.finish_plan(self.window_poses(seq, inp), inp, rng, t0, time.perf_counter() - t0)
