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

Composed of the shared parts of :mod:`h2g_bench.learning` (the diffusion method base with its
trainer call, sample loop, plan ends and checkpoint code; the sequence DiT; the encoders) plus what
is CosmoH2G's own: Stage I (:class:`~.model.KeyframeDenoiser`), the keyframe-conditioned Stage II
inputs, the keyframe anchoring and the position pipeline.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from h2g_bench.data.schema import Demo, Episode
from h2g_bench.geometry import axis_angle_to_matrix, canonical_grasp, make_pose, matrix_to_axis_angle
from h2g_bench.learning.representations import decode_orientation, decode_pose, encode_orientation
from h2g_bench.learning.samples import DemoInputs, GripperTargets, SampleBank, point_observation, subsample, yaw_pose
from h2g_bench.learning.sequence_denoiser import SequenceDenoiser
from h2g_bench.learning.sequence_method import Arrays, DiffusionMethod, NetworkTraining, as_tensor
from h2g_bench.methods.common.position import (
    CONTACT_MAP_TAU,
    contact_centres,
    contact_vertices,
    keyframe_positions,
)
from h2g_bench.plan import GripperPlan, PlanError
from h2g_bench.registry import CheckpointError

from .config import CosmoH2GConfig
from .model import KeyframeDenoiser, stage2_denoiser

CHECKPOINT_DIR = Path(__file__).parent / "checkpoints"
# every config field the Stage I network or its training depends on
STAGE1_FIELDS = ("representation", "use_contact_map", "n_object_points", "n_hand_points", "scale", "yaw_augment",
                 "dim", "heads", "depth_stage1", "planes", "blocks", "knn", "diffusion_steps", "schedule",
                 "steps_stage1", "batch_size", "lr", "weight_decay", "ema_decay", "seed")
STAGE1_STREAM = 1  # Stage I's trainer seed offset (Stage II's is the shared MODEL_STREAM, 2)


class CosmoH2GMethod(DiffusionMethod):
    """The implementation shared by ``cosmoh2g`` and its registered ablations (see the package doc).

    ``self.stage1`` is Stage I; ``self.model`` (checkpoint key ``stage2``) is Stage II.
    """

    config_class = CosmoH2GConfig
    checkpoint_dir = CHECKPOINT_DIR
    stage1: KeyframeDenoiser
    inference_settings = ("sampler", "sample_steps", "batch_keyframes")

    def build(self) -> None:
        self.stage1 = KeyframeDenoiser(self.config).eval()
        super().build()

    def build_model(self) -> SequenceDenoiser:
        return stage2_denoiser(self.config)

    def nets(self) -> dict[str, torch.nn.Module]:
        return {"stage1": self.stage1, **super().nets()}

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
        code = None if pose is None else self.pose_codes(pose, yaw, o)
        return X, cm[io_], Hh, code

    def _stage2_arrays(self, inp: DemoInputs, rng: np.random.Generator, yaw: np.ndarray, start: np.ndarray,
                       end: np.ndarray, seq: np.ndarray | None = None, key_noise: float | None = None) -> Arrays:
        """One Stage II sample: (object, contact map, hand sequence, start and end codes), target code.

        ``key_noise`` (training only, drawn even when 0 so that the random stream does not depend on
        its value) perturbs the keyframe codes.
        """
        cfg: CosmoH2GConfig = self.config
        o = inp.origin_start
        X, C, Hs = point_observation(inp, rng, yaw, cfg.n_object_points, cfg.seq_hand_points, cfg.scale)
        ks, ke = self.pose_codes(start, yaw, o), self.pose_codes(end, yaw, o)
        code = None
        if seq is not None:
            code = (self.pose_codes(seq, yaw, o) if cfg.stage2 == "direct"
                    else encode_orientation(yaw_pose(seq, yaw, o)[:, :3, :3], cfg.representation, cfg.scale))
        if key_noise is not None:
            ks = ks + key_noise * rng.standard_normal(ks.shape)
            ke = ke + key_noise * rng.standard_normal(ke.shape)
        return (X, C, Hs, ks, ke), code

    def _stage2_training_sample(self, inp: DemoInputs, rng: np.random.Generator, yaw: np.ndarray,
                                target: GripperTargets) -> Arrays:
        """Stage II in training is conditioned on the paired gripper's keyframes, perturbed."""
        return self._stage2_arrays(inp, rng, yaw, target.start, target.end, target.seq,
                                   key_noise=self.config.keyframe_noise)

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
            reused = {"stage1": self.adopt_stage1(stage1_from)}
            stages = tuple(s for s in stages if s != 1)
        bank = SampleBank(list(train_episodes), cfg.n_frames)
        runs = []
        if 1 in stages:
            runs.append(NetworkTraining("stage1", "stage1", STAGE1_STREAM, cfg.steps_stage1, self._stage1_loss(bank)))
        if 2 in stages:
            runs.append(self.model_training(bank, cfg.steps_stage2, self._stage2_training_sample))
        return self.train_networks(runs, len(bank), workdir=workdir, resume=resume, progress=progress,
                                   provenance=provenance, reused=reused)

    def _stage1_loss(self, bank: SampleBank):
        """Stage I batches: each sample the start or the end keyframe (even odds) of a random episode."""
        cfg: CosmoH2GConfig = self.config

        def loss(step: int, rng: np.random.Generator, gen: torch.Generator) -> torch.Tensor:
            X, C, Hh, A = [], [], [], []
            for i in rng.integers(len(bank), size=cfg.batch_size):
                which = "start" if rng.random() < 0.5 else "end"
                tgt = bank.targets[i].start if which == "start" else bank.targets[i].end
                x, c, h, a = self._stage1_arrays(bank.inputs[i], which, rng, bank.random_yaw(rng, cfg.yaw_augment), tgt)
                X.append(x), C.append(c), Hh.append(h), A.append(a)
            cond = self.stage1.encode(as_tensor(X), as_tensor(C), as_tensor(Hh))
            return self.denoising_loss(self.stage1, cond, as_tensor(A), gen)

        return loss

    def adopt_stage1(self, path: str | Path) -> dict[str, Any]:
        other = type(self).load(path)
        diff = {f: (getattr(self.config, f), getattr(other.config, f)) for f in STAGE1_FIELDS
                if getattr(self.config, f) != getattr(other.config, f)}
        if diff:
            raise CheckpointError(f"{path}: its Stage I was trained with different settings {diff}; train Stage I instead")
        self.stage1.load_state_dict(other.stage1.state_dict(), strict=True)
        return {**other.provenance.get("train", {}).get("stages", {}).get("stage1", {}),
                "from": str(path), "from_checkpoint_hash": other.checkpoint_hash()}

    # ================================================================== inference
    @torch.inference_mode()
    def keyframes(self, inp: DemoInputs, rng: np.random.Generator, gen: torch.Generator, sampler: str | None = None,
                  steps: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Stage I: world TCP poses at the starting and terminal frames."""
        cfg: CosmoH2GConfig = self.config
        origins = (inp.origin_start, inp.origin_end)
        if cfg.batch_keyframes:  # both keyframes in one batched reverse run, the same draws in the same order
            arrays = [self._stage1_arrays(inp, which, rng, np.eye(3))[:3] for which in ("start", "end")]
            X, C, Hh = (torch.stack([as_tensor(a[k]) for a in arrays]) for k in range(3))
            codes = self.denoise_many(self.stage1, self.stage1.encode(X, C, Hh), (1, self.stage1.action_dim), gen,
                                      sampler, steps)
            return tuple(decode_pose(c, cfg.representation, o, cfg.scale) for c, o in zip(codes, origins))
        out = []
        for which, o in zip(("start", "end"), origins):
            X, C, Hh, _ = self._stage1_arrays(inp, which, rng, np.eye(3))
            cond = self.stage1.encode(as_tensor(X)[None], as_tensor(C)[None], as_tensor(Hh)[None])
            code = self.denoise(self.stage1, cond, (1, self.stage1.action_dim), gen, sampler, steps)
            out.append(decode_pose(code, cfg.representation, o, cfg.scale))
        return out[0], out[1]

    @torch.inference_mode()
    def sequence(self, inp: DemoInputs, start: np.ndarray, end: np.ndarray, rng: np.random.Generator,
                 gen: torch.Generator, sampler: str | None = None, steps: int | None = None) -> np.ndarray:
        """Stage II: (n_frames, 3, 3) orientations, or (n_frames, 4, 4) poses for ``direct``."""
        cfg: CosmoH2GConfig = self.config
        args, _ = self._stage2_arrays(inp, rng, np.eye(3), start, end)
        cond = self.model.encode(*(as_tensor(a)[None] for a in args))
        code = self.sequence_code(cond, gen, sampler, steps)
        if cfg.stage2 == "direct":
            return decode_pose(code, cfg.representation, inp.origin_start, cfg.scale)
        return decode_orientation(code, cfg.representation, cfg.scale)

    def plan(self, demo: Demo, *, rng: np.random.Generator, sampler: str | None = None,
             steps: int | None = None) -> GripperPlan:
        cfg: CosmoH2GConfig = self.config
        t0 = time.perf_counter()
        inp, gen = self.plan_inputs(demo, rng)
        g0, g1 = inp.window
        Ws, We = self.keyframes(inp, rng, gen, sampler, steps)
        seq = self.sequence(inp, Ws, We, rng, gen, sampler, steps)
        t_net = time.perf_counter() - t0
        H = np.asarray(demo.hand_points, dtype=float)
        if cfg.stage2 == "direct":
            P = self.window_poses(seq, inp)
        else:
            R = self.window_poses(np.stack([make_pose(r) for r in seq]), inp)[:, :3, :3]
            if cfg.anchor_keyframes:
                R = anchor(R, Ws[:3, :3], We[:3, :3] if cfg.use_end_action else None)
            verts = contact_vertices(H[g0], inp.object_start)
            if len(verts) < 3:  # no contact observed: the hand points nearest to the object
                d = np.linalg.norm(H[g0][:, None] - inp.object_start[None, ::8], axis=2).min(1)
                verts = np.argsort(d)[:16]
            centres = contact_centres(H[g0 : g1 + 1], verts)
            from h2g_bench.sdf import shared_sdf

            if demo.mesh is None:
                raise PlanError("cosmoh2g needs the object mesh for the grasp optimisation (Eq. 3)")
            obj = np.asarray(demo.object_points, dtype=float)
            pos = keyframe_positions(
                centres, R[0], R[-1], shared_sdf(demo.mesh), demo.object_pose_start, demo.object_pose_end, obj,
                inp.object_start[inp.contact_start > CONTACT_MAP_TAU], inp.object_end[inp.contact_end > CONTACT_MAP_TAU])
            P = np.stack([make_pose(r, p) for r, p in zip(R, pos)])
        return self.finish_plan(P, inp, rng, t0, t_net)


def anchor(R: np.ndarray, R_start: np.ndarray, R_end: np.ndarray | None) -> np.ndarray:
    """Bend a rotation sequence so its ends equal the given keyframes (up to the gripper's 180° symmetry):
    the residual rotation at each end is spread linearly to zero at the other end."""
    n = len(R)
    s = np.linspace(0, 1, n)
    d0 = matrix_to_axis_angle(R[0].T @ canonical_grasp(R[0], R_start))
    d1 = np.zeros(3) if R_end is None else matrix_to_axis_angle(R[-1].T @ canonical_grasp(R[-1], R_end))
    return np.stack([R[i] @ axis_angle_to_matrix((1 - s[i]) * d0 + s[i] * d1) for i in range(n)])
