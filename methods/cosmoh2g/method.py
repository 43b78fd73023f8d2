"""CosmoH2G as a transfer method: training both stages, inference, post-optimisation, checkpoints.

Inference (paper §"Method"):

1. Stage I samples the grasp pose at the starting frame and, independently, the release pose at
   the terminal frame, each from the object (+ contact map) and the hand surface of that frame.
2. Stage II samples the orientation sequence over the manipulation (``n_frames`` frames by
   progress), conditioned on the object, the hand sequence and both Stage I actions.
3. Positions come from the hand contact centres under the grasp-region alignment prior, then
   Eq. 3 at both keyframes, Eq. 4 smoothing and Eq. 5 IK feasibility
   (:mod:`h2g_bench.methods.common.position`). With ``anchor_keyframes`` the orientation
   sequence is bent so that its ends coincide with Stage I's keyframes (the residual rotation is
   spread linearly along the sequence); Stage I is the dedicated, more precise keyframe model.

The ``direct`` Stage II strategy generates positions too and skips steps 3's Eqs. 3–4.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from h2g_bench.data.schema import Demo, Episode
from h2g_bench.geometry import axis_angle_to_matrix, canonical_grasp, make_pose, matrix_to_axis_angle
from h2g_bench.learning.checkpoint import LearnedMethod
from h2g_bench.learning.diffusion import Diffusion
from h2g_bench.learning.representations import decode_orientation, decode_pose, encode_orientation, encode_pose
from h2g_bench.learning.samples import DemoInputs, SampleBank, demo_inputs, resample_poses, subsample, yaw_pose
from h2g_bench.learning.trainer import plot_losses, train
from h2g_bench.methods.common.position import (
    CONTACT_MAP_TAU,
    contact_centres,
    contact_vertices,
    finalize_plan,
    keyframe_positions,
)
from h2g_bench.plan import GripperPlan, PlanError
from h2g_bench.registry import CheckpointError

from .config import CosmoH2GConfig, make_config
from .model import KeyframeDenoiser, SequenceDenoiser, UnetSequenceDenoiser

CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"
# every config field the Stage I network or its training depends on
STAGE1_FIELDS = ("representation", "use_contact_map", "n_object_points", "n_hand_points", "scale", "yaw_augment",
                 "dim", "heads", "depth_stage1", "planes", "blocks", "knn", "diffusion_steps", "schedule",
                 "steps_stage1", "batch_size", "lr", "weight_decay", "ema_decay", "seed")


def _t(x: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=torch.float32)


class CosmoH2GMethod(LearnedMethod):
    """The implementation shared by ``cosmoh2g`` and its registered ablations (see the package doc)."""

    config_class = CosmoH2GConfig
    checkpoint_dir = CHECKPOINT_DIR
    inference_settings = ("sampler", "sample_steps")  # how the trained denoiser is sampled, not what it is

    def __init__(self, config: CosmoH2GConfig | None = None):
        super().__init__(config)
        cfg: CosmoH2GConfig = self.config
        torch.manual_seed(cfg.seed)
        self.stage1 = None if cfg.single_stage else KeyframeDenoiser(cfg).eval()
        self.stage2 = self.build_sequence_model(cfg).eval()
        self.diffusion = Diffusion(cfg.diffusion_steps, cfg.schedule, cfg.prediction)

    @staticmethod
    def build_sequence_model(cfg: CosmoH2GConfig) -> torch.nn.Module:
        return (UnetSequenceDenoiser if cfg.denoiser == "unet1d" else SequenceDenoiser)(cfg)

    def nets(self) -> dict[str, torch.nn.Module]:
        return {k: v for k, v in (("stage1", self.stage1), ("stage2", self.stage2)) if v is not None}

    # a baseline's own sizes per preset, applied over CosmoH2G's preset (Diffusion Policy's U-Net widths, ...)
    preset_overrides: dict[str, dict[str, Any]] = {}

    @classmethod
    def make_config(cls, preset: str = "cpu", **overrides: Any) -> CosmoH2GConfig:
        """A preset (``cpu``, ``paper``, ``tiny``) with this method's preset sizes and switches applied."""
        return make_config(preset, cls.config_class, **{**cls.preset_overrides.get(preset, {}), **cls.default_overrides,
                                                        **overrides})

    # ================================================================== inputs and targets
    def _stage1_arrays(self, inp: DemoInputs, which: str, rng: np.random.Generator, yaw: np.ndarray,
                       pose: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        cfg: CosmoH2GConfig = self.config
        o = inp.origin_start if which == "start" else inp.origin_end
        obj = inp.object_start if which == "start" else inp.object_end
        cm = inp.contact_start if which == "start" else inp.contact_end
        hand = inp.hand_start if which == "start" else inp.hand_end
        io_, ih = subsample(rng, len(obj), cfg.n_object_points), subsample(rng, len(hand), cfg.n_hand_points)
        X = ((obj[io_] - o) @ yaw.T) * cfg.scale
        Hh = ((hand[ih] - o) @ yaw.T) * cfg.scale
        code = None if pose is None else encode_pose(yaw_pose(pose, yaw, o), cfg.representation, o, cfg.scale)
        return X, cm[io_], Hh, code

    def _stage2_arrays(self, inp: DemoInputs, rng: np.random.Generator, yaw: np.ndarray, start: np.ndarray,
                       end: np.ndarray, seq: np.ndarray | None = None,
                       key_noise: float | None = None) -> tuple[tuple[np.ndarray, ...], np.ndarray | None]:
        """One sample of the sequence network: (the arguments of its ``encode``, the target code).

        A subclass whose network sees other inputs (Track2Act's initial actions, Im2Flow2Act's
        object flow) overrides this and keeps the contract. ``key_noise`` (training only, drawn
        even when 0 so that the random stream does not depend on its value) perturbs the keyframe codes.
        """
        cfg: CosmoH2GConfig = self.config
        o = inp.origin_start
        io_ = subsample(rng, len(inp.object_start), cfg.n_object_points)
        ih = subsample(rng, inp.hand_seq.shape[1], cfg.seq_hand_points)
        X = ((inp.object_start[io_] - o) @ yaw.T) * cfg.scale
        Hs = ((inp.hand_seq[:, ih] - o) @ yaw.T) * cfg.scale
        ks = encode_pose(yaw_pose(start, yaw, o), cfg.representation, o, cfg.scale)
        ke = encode_pose(yaw_pose(end, yaw, o), cfg.representation, o, cfg.scale)
        code = None
        if seq is not None:
            sy = yaw_pose(seq, yaw, o)
            code = (encode_pose(sy, cfg.representation, o, cfg.scale) if cfg.stage2 == "direct"
                    else encode_orientation(sy[:, :3, :3], cfg.representation, cfg.scale))
        if key_noise is not None:
            ks = ks + key_noise * rng.standard_normal(ks.shape)
            ke = ke + key_noise * rng.standard_normal(ke.shape)
        return (X, inp.contact_start[io_], Hs, ks, ke), code

    # ================================================================== training
    def fit(self, train_episodes: list[Episode], *, config: Any = None, progress: bool = True,
            workdir: str | Path | None = None, resume: bool = True, stages: tuple[int, ...] = (1, 2),
            provenance: dict[str, Any] | None = None, stage1_from: str | Path | None = None) -> dict[str, Any]:
        """Train the requested stages on paired episodes; resumable from ``workdir``.

        ``stage1_from`` takes Stage I from another checkpoint instead of training it, allowed only
        when every field Stage I depends on is equal (then training it again would reproduce the
        same weights: the ``no-end-action`` and ``direct`` ablations change Stage II only).
        """
        cfg: CosmoH2GConfig = self.config
        reused = None
        if stage1_from is not None:
            reused = self.adopt_stage1(stage1_from)
        if stage1_from is not None or self.stage1 is None:
            stages = tuple(s for s in stages if s != 1)
        bank = SampleBank(list(train_episodes), cfg.n_frames)
        workdir = Path(workdir) if workdir is not None else Path(".cache") / "train" / self.name
        B = cfg.batch_size

        def loss_stage1(step, rng, gen):
            X, C, Hh, A = [], [], [], []
            for i in rng.integers(len(bank), size=B):
                which = "start" if rng.random() < 0.5 else "end"
                tgt = bank.targets[i].start if which == "start" else bank.targets[i].end
                x, c, h, a = self._stage1_arrays(bank.inputs[i], which, rng, bank.random_yaw(rng, cfg.yaw_augment), tgt)
                X.append(x), C.append(c), Hh.append(h), A.append(a)
            return self._diffusion_loss(self.stage1, self.stage1.encode(_t(X), _t(C), _t(Hh)), _t(A), gen)

        def loss_stage2(step, rng, gen):
            args, S = [], []
            for i in rng.integers(len(bank), size=B):
                tg = bank.targets[i]
                a, s = self._stage2_arrays(bank.inputs[i], rng, bank.random_yaw(rng, cfg.yaw_augment),
                                           tg.start, tg.end, tg.seq, key_noise=cfg.keyframe_noise)
                args.append(a), S.append(s)
            return self.sequence_loss(self.stage2.encode(*(_t(col) for col in zip(*args))), _t(S), gen)

        report: dict[str, Any] = {"train_episodes": len(bank), "stages": {}}
        logs = {}
        plan = ((1, "stage1", loss_stage1, cfg.steps_stage1), (2, "stage2", loss_stage2, cfg.steps_stage2))
        for stage, net, fn, steps in plan:
            if stage not in stages:
                continue
            module = getattr(self, net)
            ema, res = train(module, fn, steps=steps, lr=cfg.lr, seed=cfg.seed + stage, workdir=workdir, name=net,
                             weight_decay=cfg.weight_decay, ema_decay=cfg.ema_decay,
                             checkpoint_every=cfg.checkpoint_every, resume=resume, progress=progress)
            setattr(self, net, ema)
            logs[net] = res.log
            report["stages"][net] = {"steps": res.steps, "final_loss": res.final_loss, "seconds": round(res.seconds, 1),
                                     "samples_per_s": round(B * max(res.steps, 1) / max(res.seconds, 1e-9), 2)}
        if logs:
            plot_losses(logs, workdir / "loss.png")
        if reused:
            report["stages"]["stage1"] = reused
        self.provenance = {**(provenance or {}), "train": report}
        self.trained()
        return report

    def adopt_stage1(self, path: str | Path) -> dict[str, Any]:
        if self.stage1 is None:
            raise CheckpointError("a single-stage model has no Stage I to take from another checkpoint")
        other = type(self).load(path)
        diff = {f: (getattr(self.config, f), getattr(other.config, f)) for f in STAGE1_FIELDS
                if getattr(self.config, f) != getattr(other.config, f)}
        if diff:
            raise CheckpointError(f"{path}: its Stage I was trained with different settings {diff}; train Stage I instead")
        self.stage1.load_state_dict(other.stage1.state_dict(), strict=True)
        return {**other.provenance.get("train", {}).get("stages", {}).get("stage1", {}),
                "from": str(path), "from_checkpoint_hash": other.checkpoint_hash()}

    def _diffusion_loss(self, net, cond: torch.Tensor, x0: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        return self.diffusion.loss(lambda x_t, t: net(x_t, t, cond), x0, gen)

    # The two hooks a sequence model other than a denoiser (ACT's CVAE) overrides:
    def sequence_loss(self, cond: torch.Tensor, target: torch.Tensor, gen: torch.Generator) -> torch.Tensor:
        """Training loss of the sequence network on a batch of codes (B, T, d)."""
        return self._diffusion_loss(self.stage2, cond, target, gen)

    def sequence_code(self, cond: torch.Tensor, gen: torch.Generator, sampler: str | None, steps: int | None) -> np.ndarray:
        """One generated code sequence (T, d) for a single condition."""
        return self._sample(self.stage2, cond, (1, self.config.n_frames, self.stage2.out_dim), gen, sampler, steps)

    # ================================================================== inference
    def _sample(self, net, cond: torch.Tensor, shape: tuple[int, ...], gen: torch.Generator,
                sampler: str | None, steps: int | None) -> np.ndarray:
        cfg: CosmoH2GConfig = self.config
        x = self.diffusion.sample(lambda x_t, t: net(x_t, t, cond), shape, sampler=sampler or cfg.sampler,
                                  steps=steps or cfg.sample_steps, generator=gen, clip=cfg.clip)
        return x[0].double().numpy()

    @torch.no_grad()
    def keyframes(self, inp: DemoInputs, rng: np.random.Generator, gen: torch.Generator, sampler: str | None = None,
                  steps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Stage I: world TCP poses at the starting and terminal frames."""
        cfg: CosmoH2GConfig = self.config
        out = []
        for which, o in (("start", inp.origin_start), ("end", inp.origin_end)):
            X, C, Hh, _ = self._stage1_arrays(inp, which, rng, np.eye(3))
            cond = self.stage1.encode(_t(X)[None], _t(C)[None], _t(Hh)[None])
            code = self._sample(self.stage1, cond, (1, self.stage1.action_dim), gen, sampler, steps)
            out.append(decode_pose(code, cfg.representation, o, cfg.scale))
        return out[0], out[1]

    @torch.no_grad()
    def sequence(self, inp: DemoInputs, start: np.ndarray, end: np.ndarray, rng: np.random.Generator,
                 gen: torch.Generator, sampler: str | None = None, steps: int | None = None) -> np.ndarray:
        """Stage II: (n_frames, 3, 3) orientations, or (n_frames, 4, 4) poses for ``direct``."""
        cfg: CosmoH2GConfig = self.config
        args, _ = self._stage2_arrays(inp, rng, np.eye(3), start, end)
        cond = self.stage2.encode(*(_t(a)[None] for a in args))
        code = self.sequence_code(cond, gen, sampler, steps)
        if cfg.stage2 == "direct":
            return decode_pose(code, cfg.representation, inp.origin_start, cfg.scale)
        return decode_orientation(code, cfg.representation, cfg.scale)

    def plan(self, demo: Demo, *, rng: np.random.Generator, sampler: str | None = None,
             steps: int | None = None) -> GripperPlan:
        cfg: CosmoH2GConfig = self.config
        t0 = time.perf_counter()
        inp = demo_inputs(demo, cfg.n_frames)
        g0, g1 = inp.window
        n = g1 - g0 + 1
        if n < 2:
            raise PlanError(f"manipulation window has {n} frame(s)")
        gen = torch.Generator()
        gen.manual_seed(int(rng.integers(2**62)))
        if self.stage1 is None:  # single stage: no keyframes; the sequence network ignores them
            Ws = We = np.eye(4)
        else:
            Ws, We = self.keyframes(inp, rng, gen, sampler, steps)
        seq = self.sequence(inp, Ws, We, rng, gen, sampler, steps)
        t_net = time.perf_counter() - t0
        s_T, s_N = np.linspace(0, 1, cfg.n_frames), np.linspace(0, 1, n)
        H = np.asarray(demo.hand_points, dtype=float)
        if cfg.stage2 == "direct":
            P = resample_poses(seq, s_T, s_N)
        else:
            R = resample_poses(np.stack([make_pose(r) for r in seq]), s_T, s_N)[:, :3, :3]
            if cfg.anchor_keyframes:
                R = anchor(R, Ws[:3, :3], We[:3, :3] if cfg.use_end_action else None)
            verts = contact_vertices(H[g0], inp.object_start)
            if len(verts) < 3:  # no contact observed: the hand points nearest to the object
                d = np.linalg.norm(H[g0][:, None] - inp.object_start[None, ::8], axis=2).min(1)
                verts = np.argsort(d)[:16]
            centres = contact_centres(H[g0 : g1 + 1], verts)
            from h2g_bench.sdf import GridSDF

            if demo.mesh is None:
                raise PlanError("cosmoh2g needs the object mesh for the grasp optimisation (Eq. 3)")
            obj = np.asarray(demo.object_points, dtype=float)
            pos = keyframe_positions(
                centres, R[0], R[-1], GridSDF(demo.mesh), demo.object_pose_start, demo.object_pose_end, obj,
                inp.object_start[inp.contact_start > CONTACT_MAP_TAU], inp.object_end[inp.contact_end > CONTACT_MAP_TAU])
            P = np.stack([make_pose(r, p) for r, p in zip(R, pos)])
        plan = finalize_plan(P, inp.timestamps, rng, info={"plan_seconds_networks": round(t_net, 3)})
        plan.info["plan_seconds"] = round(time.perf_counter() - t0, 3)
        return plan


def anchor(R: np.ndarray, R_start: np.ndarray, R_end: np.ndarray | None) -> np.ndarray:
    """Bend a rotation sequence so its ends equal the given keyframes (up to the gripper's 180° symmetry):
    the residual rotation at each end is spread linearly to zero at the other end."""
    n = len(R)
    s = np.linspace(0, 1, n)
    d0 = matrix_to_axis_angle(R[0].T @ canonical_grasp(R[0], R_start))
    d1 = np.zeros(3) if R_end is None else matrix_to_axis_angle(R[-1].T @ canonical_grasp(R[-1], R_end))
    return np.stack([R[i] @ axis_angle_to_matrix((1 - s[i]) * d0 + s[i] * d1) for i in range(n)])
