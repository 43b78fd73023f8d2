"""H2G-Synth: paired hand / UMI demonstrations generated the way the paper's dataset was collected.

Per episode (one task on one object, DESIGN §4 and the paper's section "Dataset"):

1. Start: a stable resting pose of the object (trimesh) at a random yaw and table position.
2. Grasp: an antipodal, collision-free grasp reachable by one R1 Lite arm, approaching from above
   or from the side; the demonstrator's hand is placed on the same contact region by optimisation
   (:mod:`h2g_bench.synth.grasp_synthesis`), and the UMI grasp is then moved onto the hand's contact
   centre — the operator imitates the hand's contact area and grasp orientation. A flip needs a
   grasp usable at both resting faces; revision 4 places the hand directly on one
   (``flip_grasps="placed"``, :mod:`h2g_bench.synth.hand_first`), since the fit rarely holds on them,
   and revision 5 places every hold so (``start_grasps="placed"``), on grasps an arm reaches.
3. Motion: in-plane rotation, vertical flip (another resting pose) or a plain transfer; lift,
   carry through a spatial marker, lower; min-jerk timing (:mod:`h2g_bench.synth.motion`). The
   object follows the hand rigidly with a little in-hand slip. Like a human operator imitating
   within the robot's reach, only motions whose gripper poses the robot can follow are kept.
   Each take draws its motion, so the kept mix drifts from ``motion_mix`` to the motions that
   succeed most (``slot_motion_takes`` fixes a slot's first takes; measured, not used: see there).
4. Paired UMI execution: its own pace (time warp), small smooth path and orientation deviations
   that vanish where the object rests (the paper keeps pairs whose start and end object poses agree).
5. Pair filter: trajectory similarity of UMI TCP vs hand contact centre ≥ 0.9 (metric of
   :mod:`h2g_bench.metrics`).
6. Observations (:mod:`h2g_bench.synth.observe`): estimator-noised hand, 2-D object tracks, contact
   maps from the observed hand.
7. Physical validation: the paired UMI trajectory is replayed on the simulated robot (the oracle);
   optionally exactly as a default run will replay it (``validation_replay``; no revision uses it yet).

Everything is drawn from seeds derived from (base seed, object id, attempt), so the output does
not depend on the number of worker processes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from h2g_bench.data.hand_codec import quantize_hand_points
from h2g_bench.data.schema import Episode
from h2g_bench.geometry import (
    FLIP_Z,
    axis_angle_to_matrix,
    geodesic_angle,
    interpolate_pose,
    invert_pose,
    make_pose,
    min_jerk,
    normalize,
    resample_poses,
    rot_z,
    transform_points,
)
from h2g_bench.grasping import (
    Grasp,
    approach_ok,
    clears_table,
    sample_antipodal,
    snap_grasp_to_contact,
    table_feasible_grasps,
    table_feasible_mask,
)
from h2g_bench.grippers import UMI
from h2g_bench.metrics import trajectory_similarity
from h2g_bench.sdf import GridSDF
from h2g_bench.seeding import derive_seed
from h2g_bench.sim.cameras import CAMERAS
from h2g_bench.sim.kinematics import arm_kinematics
from h2g_bench.sim.robot import ARMS
from h2g_bench.sim.scene_constants import TABLE_TOP_Z
from h2g_bench.synth.grasp_synthesis import JACOBIANS, HandGrasp, choose_grasp_type, fit_hand
from h2g_bench.synth.hand import HandModel, HandPose, open_pose
from h2g_bench.synth.motion import FPS, deviate_poses, object_path, time_warp
from h2g_bench.synth.observe import (
    MIN_ADULT_SCALE,
    TRACKER_DRAWS,
    DepthNoise,
    EstimatorNoise,
    PoseTrackerNoise,
    contact_map,
    depth_at_pixels,
    hand_contact_centre,
    observe_hand,
    observe_object_pose,
    occlusion_fraction,
    splat_radius_px,
    track_points,
)


@dataclass(frozen=True)
class GeneratorConfig:
    """Parameters of the generator; all are recorded in dataset.json."""

    object_points: int = 1024
    hand_points: int = 778
    track_points: int = 48
    similarity_threshold: float = 0.9
    # UMI deviation model. Target: retained pairs with mean similarity ≈ 0.957 (paper). These defaults
    # (revision 2) give mean 0.943 / median 0.946 on mini (seed 0): even with no deviation the hand's
    # contact centre sits 6.6 mm (mean) from the UMI TCP. Revision 3 (suites.REVISIONS) calibrates:
    # centres within 8 mm (max_centre_offset) and 1.5 mm / 2.5° deviations reach 0.957 / 0.958.
    umi_sigma_pos: float = 0.0035
    umi_sigma_rot_deg: float = 3.5
    umi_speed_range: tuple[float, float] = (0.85, 1.2)
    slip_max_mm: float = 2.0
    slip_max_deg: float = 2.0
    workspace_x: tuple[float, float] = (0.36, 0.54)
    workspace_y: tuple[float, float] = (-0.26, 0.26)
    # Start → target distance of the object's origin in the table plane (m). Revisions 2, 3 draw it
    # from displacement_range and then clip the target into the workspace, so some targets lay
    # within the 7 cm success radius of the start and an arm that never moved passed them (issue 19).
    # min_displacement > 0 (revision 4): the direction is redrawn until the target lies inside the
    # workspace unclipped, so every target is at least displacement_range[0] ≥ min_displacement away.
    displacement_range: tuple[float, float] = (0.08, 0.24)
    min_displacement: float = 0.0
    target_directions: int = 16  # directions tried for an unclipped target before the take is rejected
    motion_mix: dict[str, float] = field(default_factory=lambda: {"flip": 0.40, "in_plane": 0.45, "transfer": 0.15})
    max_attempts_per_episode: int = 6
    # further takes for an evaluation case still empty after the standard budget (its object is kept)
    eval_extra_attempts: int = 24
    task_tries: int = 4  # start poses tried per attempt
    max_centre_offset: float = 0.012  # m between the hand's contact centre and the UMI TCP
    # For a flip, choose the target resting face first and grasp only where the hand still fits after
    # the flip (as a person does). Off in generator revision 2 (the shipped data); see _plan_task.
    flip_aware_grasps: bool = False
    # Which face a flip lands on. "random" (revisions 2, 3): any other stable face, so a flip whose
    # face no start grasp fits is rejected (371 takes on revision 3's mini) and the take is redrawn.
    # "fitting": a face, by resting probability, that some start grasp still fits after the flip.
    flip_face: str = "random"
    # How many takes of a slot ask for the slot's own motion (slot_motion) before later takes draw
    # their own. 0 (revisions 2, 3): every take draws, so a failed flip was redrawn as any motion, and
    # as flips fail most the kept flips fell to 12.8 % of training episodes against 40 % asked for.
    # >0: a demonstrator asked to flip tries the flip again. With fitted flips (flip_grasps="fit") it did
    # not pay: with every take fixed, mini's evaluation objects test-001 and test-005 were replaced 5
    # times and kept 2 and 3 of 8 cases; with 3 takes, 8 evaluation objects kept 5 flips instead of 4 at
    # +33 % CPU per episode and left one case empty. With placed flips, which plan 1 try in 8 on those
    # objects, 4 takes (draft revision 4) keep 34 % flips on them at less CPU than fitted flips without.
    slot_motion_takes: int = 0
    # The same for an evaluation slot, counting its top-up takes (eval_extra_attempts) too; 0: as
    # slot_motion_takes. Why: with 4 takes, revision 4's mini kept 26.3 % flips in test and 25.0 % in
    # hand-scale (train 34.2 %): a flip slot whose 4 flip takes fail is filled by whichever motion its
    # later takes draw (69 of the 186 test cases were filled after their own-motion takes), and
    # flips fail most. A collector asked for a flip case records the flip again instead.
    eval_slot_motion_takes: int = 0
    # Where a slot asks for its motion (slot_motion_takes > 0), the share of flips asked of an object that
    # can be flipped (ObjectAsset.can_flip at flip_min_tilt_deg), the other motions keeping motion_mix's
    # proportions; an object that cannot is asked only for the other motions. 0 (revisions 2, 3):
    # motion_mix for every object. Why (draft revision 4: 0.6): a third of the objects have no two resting
    # faces 45° apart that one UMI grasp holds across (one face, or no grasp usable at two), so
    # motion_mix's 40 % of flips can only be met on the others (0.40 / 0.65 of mini's evaluation cases),
    # as a collector designs flip tasks for the objects that can be flipped.
    flip_capable_share: float = 0.0
    # A flip tips the object at least this far (ObjectAsset.tilt_deg) with flip_grasps="placed". 0 (as
    # revisions 2, 3 have it): any other resting face, including neighbours of a rounded object a few
    # degrees apart (on the draft's mini, 22 of 229 flips turned the object less than 40°). 45 (draft 4):
    # a vertical flip, as the paper has it.
    flip_min_tilt_deg: float = 0.0
    # How the physical validation replays a take: "seed0" (revisions 2, 3: executor seed 0) or
    # "as_run" (as a default `h2g-bench run --method oracle` will: the episode's executor seed, which
    # drives the IK's random restarts, and the runner's plan check). Only "as_run" guarantees that the
    # default run replays what was validated (suites.oracle_replay).
    validation_replay: str = "seed0"
    # How a flip's grasp is found. "fit" (revisions 2, 3): a table-feasible antipodal grasp first, the
    # demonstrator's hand fitted onto it. "hand_first": the hand across the axis the object tips about,
    # the UMI grasp derived from its contacts (synth.hand_first). "placed": a face some start grasp still
    # fits, the hand placed directly on such a grasp and re-aimed onto its region, the UMI imitating
    # the hand (_placed_flip, hand_first.placed_hold).
    flip_grasps: str = "fit"
    flip_grasp_tries: int = 6  # with flip_grasps="placed": grasps usable at both faces tried per start pose
    # How the hand grasp of the other motions (transfer, in-plane rotation) is found. "fit" (revisions
    # 2-4): the hand optimised onto each of up to 4 reachable antipodal grasps (grasp_synthesis.fit_hand).
    # "placed" (revision 5): the hand placed directly on a reachable grasp and re-aimed onto its
    # region, the UMI imitating the hand, as revision 4 holds its flips (_placed_start_grasp,
    # hand_first.placed_hold). Why: on revision 4, fit_hand took 68 % of generation time (train objects
    # 100-101 of full: 1,137 fits, 85 ms each, for 8 kept episodes), since most fits converge with
    # their contact centre beyond max_centre_offset and the take is thrown away.
    start_grasps: str = "fit"
    start_grasp_tries: int = 6  # with start_grasps="placed": reachable grasps a hand is placed on per take
    # The generator's reach checks end an IK attempt that has stalled (ArmKinematics.ik's stall_iters;
    # kinematics.STALL_GAIN says how it was calibrated). 0 (revisions 2-4): every attempt runs to its 80
    # iterations; 10 (revision 5); 5 (draft 6: on 1,500 random targets solved from home it loses 3.1 % of
    # the solves that converge, against 1.1 % at 10, for 17 % fewer iterations; a reach check then takes
    # its restart). The executor, and so the oracle's validation replay, never stops early.
    ik_stall_iters: int = 0
    # Placed flip holds (flip_grasps="placed") only on grasps an arm reaches at the start, as
    # start_grasps="placed" always does (_placed_hold_on's screen_reach). False (revision 4): the first
    # flip_grasp_tries grasps get a hand, and a hold out of reach is rejected after it was placed.
    hold_reach_screen: bool = False
    # Placed holds (_placed_hold_on) on a grasp whose TCP the table back-off (grasping.table_feasible_grasps,
    # up to 3 cm along the approach) moved more than this from its contacts' midpoint: the hand is aimed at
    # the TCP, so it reaches for a point that far off the object, and the hold rarely pairs. Such grasps get
    # no hand (hold_far_backoff="skip") or one after every other grasp ("last"). None (every listed revision):
    # no such rule. 0.02 m, "last" (draft 6): on mini's 42 training and validation objects (draft 6 before it),
    # grasps backed off 20-30 mm took 38 % of the placed holds' CPU time for 11 % of the usable holds (1.1 s
    # per usable hold against 0.2-0.3 s below 20 mm); skipping them cost some objects their only grasps
    # (docs/data.md).
    hold_max_backoff: float | None = None
    hold_far_backoff: str = "skip"
    # The random IK restarts of each generator reach check's first, cold solve (the placed holds' reach
    # screen, the hold, the motion's end poses and path), after the one from the arm's home pose. 4: every
    # listed revision. Why fewer (draft revision 6, issue 19 item 5): on mini's training units 0-23
    # (revision 5), 96 % of the screen's solves that converge do so from home and 1.4 % on the first
    # restart, while every grasp out of reach pays all five attempts; 1 restart keeps the same episodes
    # per slot at 11 % less CPU, 0 loses more episodes than it saves (docs/data.md, "Draft revision 6").
    # What is kept is checked as before: the hold, its motion and the oracle replay, whose executor never
    # takes this setting.
    reach_restarts: int = 4
    # A placed hold's re-aims (hand_first.placed_hold): how many, and whether one that lands further from the
    # grasp centre ends them (False, every listed revision) or the search goes on from it and keeps the hold
    # that landed nearest (True; an experiment, issue 19 item 5). Measured, not adopted (docs/data.md): at 6
    # re-aims 1.5x the pairs per placed hold, but the same kept episodes per CPU second on mini's 42 objects.
    hold_reaims: int = 3
    hold_keep_best: bool = False
    end_pose_candidates: int = 6  # end poses (yaws of a flip, turns of a rotation) tried for reach
    # the hand fit's Jacobian ("numeric": revision 2; "analytic": closed form, see fit_hand)
    hand_fit_jacobian: str = "numeric"
    hand_fit_max_nfev: int = 25
    # What the Demo's object_pose_start / object_pose_end are. "exact" (revisions 2, 3): the generator's
    # own poses, the very target SR and TOPA score against — a method that reads them reads the answer
    # (issue 19). "tracked" (revision 4): the poses a 6-D pose tracker reports (observe_object_pose),
    # the exact ones only under truth/*; the contact maps are then computed from the tracked poses too.
    object_pose_observation: str = "exact"
    # RGB-D capture (revision 4): each track also carries the depth camera's reading at its reported
    # pixel (object_tracks_depth, observe.depth_at_pixels / DepthNoise); revisions 2, 3 store none.
    track_depth: bool = False
    # The order of the point tracker's random draws (observe.track_points): "per_track" (revisions 2-5)
    # track by track within each frame, "per_frame" (draft 6) each kind of draw for a frame's tracks at
    # once — the same tracker model and noise, a tenth of its time, other bytes.
    tracker_draws: str = "per_track"
    # Store the tracks and their depth readings as float16 (revision 4): noisy observations (2 px,
    # millimetres of depth noise) lose nothing at float16's 0.5 px / 1 mm steps, and the evaluation
    # splits then fit the ≤ 80 MB a committed eval pack may take. Revisions 2, 3: float32.
    compact_tracks: bool = False
    # Store the observed hand surface as int8 offsets from the joint each point moves with
    # (data.hand_codec; revision 4): the same precision as float16 world coordinates in half the bytes,
    # since the hand was two thirds of an episode file. Revisions 2, 3: float16 points.
    compact_hand: bool = False
    # The UMI operator imitating where the hand held, not only the grasp the hand was fitted onto
    # (an experiment): when the hand's contact centre lies beyond max_centre_offset of that grasp (the fate
    # of ~85 % of the hand fits that hold, benchmarks/generation_funnel.py), another sampled antipodal
    # grasp usable at the start pose is taken if its TCP lies within max_centre_offset of the hand's
    # contact centre and its jaws within this many degrees of the fitted grasp's (either way round,
    # the jaws being symmetric). 0 (revisions 2, 3, and the draft): the take is rejected instead.
    # Measured, not adopted (docs/data.md): at 20° it cuts CPU per kept episode 1.2–1.4×, but the
    # centres it accepts lie near the bound and the pair similarity drops ~0.002, away from the paper's.
    imitation_regrasp_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, allowed in (("flip_face", ("random", "fitting")), ("validation_replay", ("seed0", "as_run")),
                              ("hand_fit_jacobian", JACOBIANS),
                              ("object_pose_observation", ("exact", "tracked")),
                              ("flip_grasps", ("fit", "hand_first", "placed")),
                              ("start_grasps", ("fit", "placed")), ("tracker_draws", TRACKER_DRAWS),
                              ("hold_far_backoff", ("skip", "last"))):
            if getattr(self, name) not in allowed:
                raise ValueError(f"GeneratorConfig.{name} must be one of {allowed}, not {getattr(self, name)!r}")
        if not 0.0 <= self.flip_capable_share < 1.0:
            raise ValueError(f"GeneratorConfig.flip_capable_share must lie in [0, 1), not {self.flip_capable_share}")
        for name in ("flip_grasp_tries", "start_grasp_tries"):
            if getattr(self, name) < 1:
                raise ValueError(f"GeneratorConfig.{name} must be at least 1, not {getattr(self, name)}")
        if self.hold_max_backoff is not None and not self.hold_max_backoff >= 0:
            raise ValueError(f"GeneratorConfig.hold_max_backoff must be None or at least 0 m, not {self.hold_max_backoff}")
        if self.reach_restarts < 0:
            raise ValueError(f"GeneratorConfig.reach_restarts must be at least 0, not {self.reach_restarts}")
        if not 0.0 <= self.imitation_regrasp_deg <= 180.0:
            raise ValueError(f"GeneratorConfig.imitation_regrasp_deg must lie in [0, 180], not {self.imitation_regrasp_deg}")
        lo, hi = self.displacement_range
        if not 0 < lo <= hi or (self.min_displacement > 0 and lo < self.min_displacement):
            raise ValueError(f"GeneratorConfig.displacement_range {self.displacement_range} must be increasing, "
                             f"positive and start at or above min_displacement {self.min_displacement}")

    def to_json(self) -> dict[str, Any]:
        from dataclasses import asdict

        return asdict(self)


@dataclass(frozen=True)
class Demonstrator:
    id: str
    group: str
    hand_length: float
    side: str = "right"


def sample_surface(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` evenly spread surface points (float64) and their face normals; even sampling can return
    fewer, so the rest is topped up uniformly. Shared by generated and imported objects."""
    pts, face = trimesh.sample.sample_surface_even(mesh, n, seed=int(rng.integers(2**31)))
    if len(pts) < n:
        extra, f2 = trimesh.sample.sample_surface(mesh, n - len(pts), seed=int(rng.integers(2**31)))
        pts, face = np.concatenate([pts, extra]), np.concatenate([face, f2])
    return pts.astype(np.float64), mesh.face_normals[face]


@dataclass
class ObjectAsset:
    """An object with everything the generator needs precomputed once."""

    object_id: str
    category: str
    family: str
    mesh: trimesh.Trimesh
    sdf: GridSDF
    points: np.ndarray
    normals: np.ndarray
    stable: list[np.ndarray]  # rotations that rest the object on the table
    stable_prob: np.ndarray
    grasps: list[Grasp]

    @classmethod
    def build(cls, object_id: str, category: str, family: str, mesh: trimesh.Trimesh, seed: int,
              n_points: int = 1024) -> ObjectAsset:
        rng = np.random.default_rng(seed)
        sdf = GridSDF(mesh)
        pts, normals = sample_surface(mesh, n_points, rng)
        transforms, probs = trimesh.poses.compute_stable_poses(mesh, n_samples=1, threshold=0.0)
        keep = [i for i in range(len(probs)) if probs[i] >= 0.05][:4] or list(range(min(1, len(probs))))
        stable = [transforms[i][:3, :3] for i in keep] or [np.eye(3)]
        p = np.asarray([probs[i] for i in keep] or [1.0], float)
        grasps = sample_antipodal(mesh, rng, sdf=sdf, n_points=160, n_approach=16)
        return cls(object_id, category, family, mesh, sdf, pts, normals, stable,
                   p / p.sum(), grasps)

    def tilt_deg(self, k: int, j: int) -> float:
        """How far the object tips between resting faces ``k`` and ``j``: the angle between the world's
        up, seen in the object's frame, at the two (a turn about the vertical does not count)."""
        u, v = self.stable[k].T[:, 2], self.stable[j].T[:, 2]
        return float(np.degrees(np.arccos(np.clip(u @ v, -1.0, 1.0))))

    def flip_partners(self, min_tilt_deg: float = 0.0) -> dict[int, list[int]]:
        """Per resting face, the other faces, tipped at least ``min_tilt_deg`` from it, that some grasp is
        usable at together with it: where a flip from that face can land holding one grasp throughout
        (table feasibility depends on the face alone, :func:`grasps_fitting_face`). Cached per tilt."""
        cache = self.__dict__.setdefault("_flip_partners", {})
        if min_tilt_deg not in cache:
            usable = [{id(g) for g in grasps_fitting_face(self, self.grasps, k)} for k in range(len(self.stable))]
            cache[min_tilt_deg] = {k: [j for j in range(len(self.stable)) if j != k and usable[k] & usable[j]
                                       and self.tilt_deg(k, j) >= min_tilt_deg] for k in range(len(self.stable))}
        return cache[min_tilt_deg]

    def can_flip(self, min_tilt_deg: float = 0.0) -> bool:
        """Whether any two resting faces, tipped at least that far apart, share a usable grasp: an object
        without such a pair cannot be flipped with the UMI."""
        return any(self.flip_partners(min_tilt_deg).values())

    def resting_pose(self, k: int, yaw: float, xy: tuple[float, float]) -> np.ndarray:
        R = rot_z(yaw) @ self.stable[k]
        z = TABLE_TOP_Z - np.min((self.mesh.vertices @ R.T)[:, 2]) + 0.0005
        return make_pose(R, [xy[0], xy[1], z])


class Rejected(Exception):
    """A candidate episode was discarded; the message says why (counted in the statistics)."""


# ----------------------------------------------------------------------------- helpers
def _reachable(arm: str, poses: list[np.ndarray], rng: np.random.Generator, cfg: GeneratorConfig) -> bool:
    """IK along the poses with warm starts (a path the arm can follow without jumping), as the generator's
    reach checks solve: the first pose cold with ``cfg.reach_restarts`` random restarts, the later ones warm
    started with one, stalled solves ended after ``cfg.ik_stall_iters``."""
    kin = arm_kinematics(arm)
    q = None
    for T in poses:
        r = kin.ik(T, q, restarts=cfg.reach_restarts if q is None else 1, rng=rng, max_iters=80,
                   stall_iters=cfg.ik_stall_iters)
        if not r.success:
            return False
        q = r.q
    return True


def _grasp_reachable(arm: str, W: np.ndarray, rng: np.random.Generator, cfg: GeneratorConfig) -> bool:
    """:func:`_reachable` for a grasp at TCP pose ``W``: the grasp, then its pre-grasp."""
    return _reachable(arm, [W, _pregrasp(W)], rng, cfg)


def _side_arm(O1: np.ndarray) -> str:
    """The arm on the object's side of the table at pose ``O1`` (y ≥ 0 is the left arm's): tried first."""
    return "left" if O1[1, 3] >= 0 else "right"


def _arms_first(arm: str) -> tuple[str, ...]:
    """Both arms, ``arm`` (the one on the object's side) first: the order every reach check tries them."""
    return (arm, *[x for x in ARMS if x != arm])


def _endpoints_reachable(arm: str, W1: np.ndarray, W2: np.ndarray, rng: np.random.Generator,
                         cfg: GeneratorConfig) -> bool:
    kin = arm_kinematics(arm)
    return all(kin.ik(T, None, restarts=cfg.reach_restarts, rng=rng, max_iters=80,
                      stall_iters=cfg.ik_stall_iters).success for T in (W1, W2))


def _target_in_workspace(xy1: tuple[float, float], dist: float, direction: float, rng: np.random.Generator,
                         cfg: GeneratorConfig) -> tuple[float, float]:
    """The target ``dist`` away from ``xy1`` in the first of ``cfg.target_directions`` directions
    (``direction``, then random ones) that keeps it inside the workspace without clipping."""
    for i in range(cfg.target_directions):
        a = direction if i == 0 else rng.uniform(0, 2 * np.pi)
        x, y = xy1[0] + dist * np.cos(a), xy1[1] + dist * np.sin(a)
        if cfg.workspace_x[0] <= x <= cfg.workspace_x[1] and cfg.workspace_y[0] <= y <= cfg.workspace_y[1]:
            return float(x), float(y)
    raise Rejected(f"no target {dist:.3f} m from the start inside the workspace")


def _pregrasp(T: np.ndarray, d: float = 0.10) -> np.ndarray:
    return T @ make_pose(None, [0, 0, -d])


# ----------------------------------------------------------------------------- episode
@dataclass
class _Task:
    O1: np.ndarray
    O2: np.ndarray
    t_obj: np.ndarray
    O_path: np.ndarray
    W_path: np.ndarray
    arm: str
    grasp: Grasp
    hand_grasp: HandGrasp
    contact_obj: np.ndarray
    kind: str


def grasps_fitting_face(obj: ObjectAsset, grasps: list[Grasp], k: int) -> list[Grasp]:
    """The grasps that a hand can still hold when the object rests on stable face ``k``.

    A turn about the vertical keeps the approach direction and every height, so this depends on the
    resting face alone, not on the yaw or the place where the object is put down.
    """
    O = obj.resting_pose(k, 0.0, (0.0, 0.0))
    return [g for g, ok in zip(grasps, table_feasible_mask(O, grasps)) if ok]


def flip_face(obj: ObjectAsset, grasps: list[Grasp], k1: int, rng: np.random.Generator,
              rule: str = "random", min_tilt_deg: float = 0.0) -> tuple[int, list[Grasp]]:
    """The face a flip from face ``k1`` lands on, and the grasps of ``grasps`` that fit both faces.

    ``rule`` is :attr:`GeneratorConfig.flip_face`; raises :class:`Rejected` when the chosen face
    ("random") or every other face ("fitting") leaves no grasp. Only faces tipped at least
    ``min_tilt_deg`` from ``k1`` count (:meth:`ObjectAsset.tilt_deg`).
    """
    others = [k for k in range(len(obj.stable)) if k != k1 and obj.tilt_deg(k1, k) >= min_tilt_deg]
    if rule == "fitting":
        fits = {k: grasps_fitting_face(obj, grasps, k) for k in others}
        others = [k for k in others if fits[k]]
        if not others:
            raise Rejected("no grasp usable at both the start and the flipped pose")
        p = obj.stable_prob[others] / obj.stable_prob[others].sum()
        k2 = int(others[int(rng.choice(len(others), p=p))])
        return k2, fits[k2]
    k2 = int(rng.choice(others))
    fitting = grasps_fitting_face(obj, grasps, k2)
    if not fitting:
        raise Rejected("no grasp usable at both the start and the flipped pose")
    return k2, fitting


@dataclass
class Placement:
    """The demonstrator's hand on one start grasp and the UMI grasp that imitates it.

    ``failure`` is "" when both can be paired, else why not: "hand fit: …" (no hand pose holds the
    grasp's contacts; the reason of :func:`~h2g_bench.synth.grasp_synthesis.fit_hand`), "no contact" or
    "centre offset" (the UMI's centre stays further than ``max_centre_offset`` from the hand's contact
    centre).
    """

    failure: str
    hand_grasp: HandGrasp | None = None
    grasp: Grasp | None = None
    contact_obj: np.ndarray | None = None
    offset: np.ndarray | None = None  # hand contact centre − UMI TCP, in the UMI grasp's frame (m)

    @property
    def ok(self) -> bool:
        return not self.failure


def place_demonstration_grasp(obj: ObjectAsset, hand: HandModel, grasp: Grasp, O1: np.ndarray, mass: float,
                              rng: np.random.Generator, cfg: GeneratorConfig) -> Placement:
    """Place the hand on ``grasp`` (object at pose ``O1``), then move the UMI grasp onto its contact centre."""
    gtype = choose_grasp_type(grasp.width, mass, rng)
    hg, why = fit_hand(hand, grasp, gtype, obj.sdf, rng, object_points=obj.points,
                       jacobian=cfg.hand_fit_jacobian, max_nfev=cfg.hand_fit_max_nfev)
    if hg is None:
        return Placement(f"hand fit: {why}")
    hand_pts_obj = transform_points(hg.T_obj_hand, hand.points(hg.pose))
    c_obj = hand_contact_centre(hand_pts_obj, obj.points)
    if c_obj is None:
        return Placement("no contact", hg)
    snapped = table_feasible_grasps(O1, [snap_grasp_to_contact(obj.mesh, obj.sdf, grasp, c_obj)])
    grasp = snapped[0] if snapped else grasp
    offset = grasp.T_obj_tcp[:3, :3].T @ (c_obj - grasp.T_obj_tcp[:3, 3])
    # the operator's imitation is only as close as the two grasps' centres: pairs whose
    # centres differ by more than this cannot pass the similarity filter, so stop early
    failure = "" if np.linalg.norm(c_obj - grasp.T_obj_tcp[:3, 3]) <= cfg.max_centre_offset else "centre offset"
    if failure and cfg.imitation_regrasp_deg > 0:
        near = imitating_grasp(obj, O1, c_obj, grasp, cfg.max_centre_offset, cfg.imitation_regrasp_deg)
        if near is not None:
            grasp, failure = near, ""
            offset = grasp.T_obj_tcp[:3, :3].T @ (c_obj - grasp.T_obj_tcp[:3, 3])
    return Placement(failure, hg, grasp, c_obj, offset)


def imitating_grasp(obj: ObjectAsset, O1: np.ndarray, centre: np.ndarray, fitted: Grasp, max_offset: float,
                    max_deg: float) -> Grasp | None:
    """The sampled antipodal grasp usable at ``O1`` whose TCP lies nearest the hand's contact ``centre``
    (object frame), within ``max_offset`` of it and with its jaws within ``max_deg`` of ``fitted``'s
    (or of its 180° turn about the approach); None if there is none. Every candidate passed the same
    friction-cone and collision checks as the grasp the hand was fitted onto (``sample_antipodal``)."""
    usable = table_feasible_grasps(O1, obj.grasps)
    if not usable:
        return None
    T = np.stack([g.T_obj_tcp for g in usable])
    dist = np.linalg.norm(T[:, :3, 3] - centre, axis=1)
    R = fitted.T_obj_tcp[:3, :3]
    turn = np.minimum(geodesic_angle(T[:, :3, :3], R), geodesic_angle(T[:, :3, :3], R @ FLIP_Z))
    ok = np.flatnonzero((dist <= max_offset) & (turn <= np.radians(max_deg)))
    return usable[int(ok[np.argmin(dist[ok])])] if len(ok) else None


def _plan_task(obj: ObjectAsset, hand: HandModel, kind: str, mass: float, rng: np.random.Generator,
               cfg: GeneratorConfig) -> _Task:
    """Start pose, grasp, hand placement and a reachable motion of the requested kind.

    Its phases draw from ``rng`` in a fixed order, which every listed revision's bytes depend on:
    the start pose here, then the start grasp (:func:`_fitted_start_grasp`, or for a flip with
    ``flip_grasps="hand_first"`` :func:`_hand_first_flip`), then the motion (:func:`_plan_motion`).
    """
    # -- start pose and grasp ------------------------------------------------------------
    # a placed flip starts on a face it can be flipped from (where some but not all faces can)
    partners = obj.flip_partners(cfg.flip_min_tilt_deg) if cfg.flip_grasps == "placed" and kind == "flip" else {}
    starts = [k for k in partners if partners[k]]
    if 0 < len(starts) < len(obj.stable):
        k1 = starts[int(rng.choice(len(starts), p=obj.stable_prob[starts] / obj.stable_prob[starts].sum()))]
    else:
        k1 = int(rng.choice(len(obj.stable), p=obj.stable_prob))
    xy1 = (rng.uniform(*cfg.workspace_x), rng.uniform(*cfg.workspace_y))
    O1 = obj.resting_pose(k1, rng.uniform(0, 2 * np.pi), xy1)
    if cfg.flip_grasps == "hand_first" and kind == "flip" and len(obj.stable) > 1:
        k2_flip, arm, hg, grasp, c_obj = _hand_first_flip(obj, hand, k1, O1, mass, rng, cfg)
    elif cfg.flip_grasps == "placed" and kind == "flip" and len(obj.stable) > 1:
        k2_flip, arm, hg, grasp, c_obj = _placed_flip(obj, hand, k1, O1, mass, rng, cfg)
    elif cfg.start_grasps == "placed" and not (kind == "flip" and len(obj.stable) > 1):
        k2_flip, arm, hg, grasp, c_obj = _placed_start_grasp(obj, hand, mass, rng, cfg, O1)
    else:
        k2_flip, arm, hg, grasp, c_obj = _fitted_start_grasp(obj, hand, kind, mass, rng, cfg, k1, O1)
    W1 = O1 @ grasp.T_obj_tcp
    return _plan_motion(obj, kind, rng, cfg, k1, k2_flip, O1, W1, arm, grasp, hg, c_obj)


def _fitted_start_grasp(obj: ObjectAsset, hand: HandModel, kind: str, mass: float, rng: np.random.Generator,
                        cfg: GeneratorConfig, k1: int, O1: np.ndarray):
    """(flip face or None, arm, hand grasp, UMI grasp, hand contact centre): a table-feasible antipodal
    grasp the robot reaches, with the demonstrator's hand fitted onto it (revisions 2, 3)."""
    feasible = table_feasible_grasps(O1, obj.grasps)
    if not feasible:
        raise Rejected("no grasp approachable from above or the side at the start pose")
    k2_flip = None
    if cfg.flip_aware_grasps and kind == "flip" and len(obj.stable) > 1:
        k2_flip, feasible = flip_face(obj, feasible, k1, rng, cfg.flip_face)
    arm = _side_arm(O1)
    # grasps the robot can reach at the start (a demonstrator imitating within the robot's reach)
    reachable: list[Grasp] = []
    for gi in rng.permutation(len(feasible))[:40]:
        W = O1 @ feasible[gi].T_obj_tcp
        if any(_grasp_reachable(a, W, rng, cfg) for a in _arms_first(arm)):
            reachable.append(feasible[gi])
            if len(reachable) == 4:
                break
    if not reachable:
        raise Rejected("no grasp reachable by either arm at the start pose")
    # -- hand on the same contact region; then the UMI imitates the hand's contact centre ----
    placed = None
    for candidate in reachable:
        placed = place_demonstration_grasp(obj, hand, candidate, O1, mass, rng, cfg)
        if placed.ok:
            break
    if placed is None or not placed.ok:
        raise Rejected("hand placement failed")
    return k2_flip, arm, placed.hand_grasp, placed.grasp, placed.contact_obj


def _hand_first_flip(obj: ObjectAsset, hand: HandModel, k1: int, O1: np.ndarray, mass: float,
                     rng: np.random.Generator, cfg: GeneratorConfig):
    """:func:`_fitted_start_grasp` for a flip by hand-first synthesis (:mod:`h2g_bench.synth.hand_first`):
    the target face first (one whose tipping axis the jaws can span, where there is one), then the
    hand along the axis the object tips about, the UMI grasp from the hand's contacts; usable at both
    faces and reached by an arm."""
    from h2g_bench.synth.hand_first import flip_axes, hand_first_flip_grasp

    others = [k for k in range(len(obj.stable)) if k != k1]
    # faces reached by tipping about an axis along which the UMI's jaws can span the object
    axes = {k: flip_axes(obj.points, obj.stable[k1], obj.stable[k], UMI.max_width - 0.004) for k in others}
    others = [k for k in others if axes[k]] or others
    p = obj.stable_prob[others] / obj.stable_prob[others].sum()
    k2 = int(others[int(rng.choice(len(others), p=p))])
    gtype = choose_grasp_type(float(np.median([g.width for g in obj.grasps])), mass, rng)
    arm = _side_arm(O1)
    why = "no try"
    for _ in range(3):
        hg, grasp, c_obj, why = hand_first_flip_grasp(obj, hand, gtype, obj.stable[k1], obj.stable[k2], rng,
                                                       axes=axes[k2] or None)
        if hg is None:
            continue
        used, grasp, why = _hold_usable(obj, O1, k2, grasp, c_obj, arm, rng, cfg)
        if used:
            return k2, used, hg, grasp, c_obj
    raise Rejected(f"hand-first flip: {why}")


def _placed_start_grasp(obj: ObjectAsset, hand: HandModel, mass: float, rng: np.random.Generator,
                        cfg: GeneratorConfig, O1: np.ndarray):
    """:func:`_fitted_start_grasp` with ``start_grasps="placed"``: the demonstrator's hand placed on up to
    ``cfg.start_grasp_tries`` table-feasible grasps that an arm reaches at the start, as :func:`_placed_flip`
    holds a flip (:func:`_placed_hold_on`)."""
    feasible = table_feasible_grasps(O1, obj.grasps)
    if not feasible:
        raise Rejected("no grasp approachable from above or the side at the start pose")
    found, why = _placed_hold_on(obj, hand, feasible, O1, None, mass, rng, cfg, cfg.start_grasp_tries, True)
    if found is None:
        raise Rejected(f"placed hold: {why}")
    return (None, *found)


def _placed_hold_on(obj: ObjectAsset, hand: HandModel, grasps: list[Grasp], O1: np.ndarray, k2: int | None,
                    mass: float, rng: np.random.Generator, cfg: GeneratorConfig, tries: int,
                    screen_reach: bool) -> tuple[tuple | None, str]:
    """((arm, hand grasp, UMI grasp, contact centre), "") for the first of ``grasps``, in random order,
    on which the demonstrator's hand is placed and re-aimed (:func:`~h2g_bench.synth.hand_first.placed_hold`)
    and the hold is usable (:func:`_hold_usable`: at the start, and at face ``k2`` for a flip); at most
    ``tries`` holds are placed. Else (None, why the last try failed).

    ``screen_reach``: a grasp no arm reaches at the start is passed over before a hand is placed on it
    (a hand costs ~65 ms, a reach check a few), and does not count as a try; the final hold, which the
    UMI's imitation moves by up to the centre bound, is checked again. Without it (revision 4's flips)
    the first ``tries`` grasps get a hand whether or not the robot can reach them. ``cfg.hold_max_backoff``
    passes over grasps the table backed off further than that, or moves them behind the others
    (``cfg.hold_far_backoff``), before the draws of the tries."""
    from h2g_bench.synth.hand_first import placed_hold

    arm = _side_arm(O1)
    arms = _arms_first(arm)
    order = rng.permutation(len(grasps))
    if cfg.hold_max_backoff is not None:  # before the reach screen and the tries
        near = np.array([_backoff(grasps[gi]) <= cfg.hold_max_backoff for gi in order], dtype=bool)
        order = order[near] if cfg.hold_far_backoff == "skip" else np.concatenate([order[near], order[~near]])
    why, tried = ("no grasp reachable by either arm at the start pose" if screen_reach else "no try"), 0
    for gi in order[:40] if screen_reach else order[:tries]:
        base = grasps[gi]
        if screen_reach:
            W = O1 @ base.T_obj_tcp
            if not any(_grasp_reachable(a, W, rng, cfg) for a in arms):
                continue
        tried += 1
        hg, grasp, c_obj, why = placed_hold(obj, hand, choose_grasp_type(base.width, mass, rng), base, rng,
                                            cfg.max_centre_offset, cfg.hold_reaims, cfg.hold_keep_best)
        if hg is not None:
            used, grasp, why = _hold_usable(obj, O1, k2, grasp, c_obj, arm, rng, cfg)
            if used:
                return (used, hg, grasp, c_obj), ""
        if tried == tries:
            break
    return None, why


def _backoff(grasp: Grasp) -> float:
    """How far the table back-off moved ``grasp``'s TCP from its contacts' midpoint, where a sampled antipodal
    grasp has it (0 for a grasp not backed off, up to the sampler's rounding)."""
    d = grasp.T_obj_tcp[:3, 3] - 0.5 * (grasp.contacts[0] + grasp.contacts[1])
    return math.sqrt(d.dot(d))


def _hold_usable(obj: ObjectAsset, O1: np.ndarray, k2: int | None, grasp: Grasp, c_obj: np.ndarray, arm: str,
                 rng: np.random.Generator, cfg: GeneratorConfig) -> tuple[str | None, Grasp, str]:
    """(the arm that reaches it, the grasp as usable at the start, "") for a placed hold that clears the
    table at the start (and, for a flip to face ``k2``, there too), pairs within ``cfg.max_centre_offset``
    and an arm reaches; else (None, the grasp, why not)."""
    at_start = table_feasible_grasps(O1, [grasp])
    if not at_start or (k2 is not None and not grasps_fitting_face(obj, at_start, k2)):
        return None, grasp, "the hold does not clear the table" + ("" if k2 is None else " at both faces")
    grasp = at_start[0]
    if np.linalg.norm(c_obj - grasp.T_obj_tcp[:3, 3]) > cfg.max_centre_offset:
        return None, grasp, "centre offset"
    W = O1 @ grasp.T_obj_tcp
    for a in _arms_first(arm):
        if _grasp_reachable(a, W, rng, cfg):
            return a, grasp, ""
    return None, grasp, "no arm reaches the hold at the start pose"


def _placed_flip(obj: ObjectAsset, hand: HandModel, k1: int, O1: np.ndarray, mass: float,
                 rng: np.random.Generator, cfg: GeneratorConfig):
    """:func:`_fitted_start_grasp` for a flip with ``flip_grasps="placed"``: the target face first, by
    resting probability among the faces that some grasp usable at the start still fits after the flip;
    then, for up to ``cfg.flip_grasp_tries`` of those grasps, the demonstrator's hand placed on it and
    re-aimed onto its region, and the UMI imitating the hand (:func:`~h2g_bench.synth.hand_first.placed_hold`);
    kept when the pair is within the centre bound, usable at both faces and reached by an arm."""
    at_start = table_feasible_grasps(O1, obj.grasps)
    if not at_start:
        raise Rejected("no grasp approachable from above or the side at the start pose")
    k2, fitting = flip_face(obj, at_start, k1, rng, "fitting", cfg.flip_min_tilt_deg)
    found, why = _placed_hold_on(obj, hand, fitting, O1, k2, mass, rng, cfg, cfg.flip_grasp_tries,
                                 cfg.hold_reach_screen)
    if found is not None:
        return (k2, *found)
    raise Rejected(f"placed flip: {why}")


def _plan_motion(obj: ObjectAsset, kind: str, rng: np.random.Generator, cfg: GeneratorConfig, k1: int,
                 k2_flip: int | None, O1: np.ndarray, W1: np.ndarray, arm: str, grasp: Grasp, hg: HandGrasp,
                 c_obj: np.ndarray) -> _Task:
    """The end pose and a motion of ``kind`` from the start grasp that an arm can follow."""
    xy1 = (O1[0, 3], O1[1, 3])
    # -- end pose: flip, in-plane rotation or transfer ------------------------------------
    others = [k for k in range(len(obj.stable)) if k != k1]
    if kind == "flip" and not others:
        kind = "in_plane"
    dist = rng.uniform(*cfg.displacement_range)
    direction = rng.uniform(0, 2 * np.pi)
    if cfg.min_displacement > 0:
        xy2 = _target_in_workspace(xy1, dist, direction, rng, cfg)
    else:  # revisions 2, 3: clipped, so the target may end up close to the start
        xy2 = (float(np.clip(xy1[0] + dist * np.cos(direction), *cfg.workspace_x)),
               float(np.clip(xy1[1] + dist * np.sin(direction), *cfg.workspace_y)))
    candidates = []
    if kind == "flip":
        k2 = k2_flip if k2_flip is not None else int(rng.choice(others))
        for yaw in np.linspace(0, 2 * np.pi, 24, endpoint=False):
            candidates.append(obj.resting_pose(k2, yaw, xy2))
    elif kind == "in_plane":
        for mag in rng.uniform(np.radians(45), np.radians(180), 8) * rng.choice([-1.0, 1.0], 8):
            O2 = obj.resting_pose(k1, 0.0, xy2)
            O2[:3, :3] = rot_z(mag) @ O1[:3, :3]
            candidates.append(O2)
    else:
        for mag in rng.uniform(-np.radians(30), np.radians(30), 6):
            O2 = obj.resting_pose(k1, 0.0, xy2)
            O2[:3, :3] = rot_z(mag) @ O1[:3, :3]
            candidates.append(O2)
    if kind == "flip":  # of the yaws that realise the flip, a person picks the least awkward wrist motion
        candidates.sort(key=lambda O2: float(geodesic_angle(W1[:3, :3], (O2 @ grasp.T_obj_tcp)[:3, :3])))
    lift = rng.uniform(0.09, 0.15)
    marker_h = rng.uniform(0.02, 0.08)
    durations = (rng.uniform(0.5, 0.8), rng.uniform(1.6, 2.8), rng.uniform(0.5, 0.8))
    chosen = None
    for O2 in candidates[: cfg.end_pose_candidates]:
        W2 = O2 @ grasp.T_obj_tcp
        if not (approach_ok(W2) and clears_table(W2, grasp.width)):
            continue
        arms = [a for a in _arms_first(arm) if _endpoints_reachable(a, W1, W2, rng, cfg)]
        if not arms:
            continue
        mid = 0.5 * (O1[:3, 3] + O2[:3, 3])
        marker = mid + [rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), lift + marker_h]
        t_obj, O_path = object_path(O1, O2, rng, lift=lift, marker=marker, durations=durations)
        W_path = O_path @ grasp.T_obj_tcp
        checks = [_pregrasp(W1), *W_path[:: max(1, len(W_path) // 8)], W_path[-1], _pregrasp(W2, 0.08)]
        if min(p[2, 3] for p in W_path) < TABLE_TOP_Z + 0.01:
            continue
        for a in arms:
            if _reachable(a, checks, rng, cfg):
                chosen = (O2, t_obj, O_path, W_path, a)
                break
        if chosen:
            break
    if chosen is None:
        raise Rejected(f"no reachable {kind} motion")
    O2, t_obj, O_path, W_path, arm = chosen
    return _Task(O1, O2, t_obj, O_path, W_path, arm, grasp, hg, c_obj, kind)



def draw_motion(cfg: GeneratorConfig, rng: np.random.Generator, mix: dict[str, float] | None = None) -> str:
    """A motion kind in the proportions of ``mix`` (default ``cfg.motion_mix``)."""
    if mix is None:  # as revisions 2, 3 draw (their bytes depend on it)
        kinds = list(cfg.motion_mix)
        return kinds[int(rng.choice(len(kinds), p=np.array([cfg.motion_mix[k] for k in kinds])))]
    kinds = list(mix)
    p = np.array([mix[k] for k in kinds], float)
    return kinds[int(rng.choice(len(kinds), p=p / p.sum()))]


def capable_mix(cfg: GeneratorConfig, can_flip: bool) -> dict[str, float]:
    """The motion mix a slot of an object asks from (``cfg.flip_capable_share``): flips at that share
    where the object can be flipped, none where it cannot, the other motions in ``cfg.motion_mix``'s
    proportions."""
    others = {k: v for k, v in cfg.motion_mix.items() if k != "flip"}
    total = sum(others.values())
    share = cfg.flip_capable_share if can_flip else 0.0
    return {"flip": share, **{k: (1.0 - share) * v / total for k, v in others.items()}}


def generate_episode(obj: ObjectAsset, demo: Demonstrator, viewpoint: str, episode_id: str, seed: int,
                     cfg: GeneratorConfig, kind: str | None = None) -> Episode:
    """One paired episode, or :class:`Rejected` with the reason.

    ``kind`` (a key of ``cfg.motion_mix``) fixes the requested motion; otherwise the take draws it.
    """
    rng = np.random.default_rng(seed)
    if not obj.grasps:
        raise Rejected("no antipodal grasp on this object")
    hand = HandModel(demo.hand_length, demo.side, cfg.hand_points, seed=derive_seed(seed, "hand"))
    mass = float(obj.mesh.volume * 1000.0)

    drawn = draw_motion(cfg, rng)  # drawn even when fixed, so the take's later draws stay where they were
    if kind is not None and kind not in cfg.motion_mix:
        raise ValueError(f"unknown motion kind '{kind}'; known: {', '.join(cfg.motion_mix)}")
    kind = kind or drawn
    task, reason = None, ""
    for _ in range(cfg.task_tries):
        try:
            task = _plan_task(obj, hand, kind, mass, rng, cfg)
            break
        except Rejected as e:
            reason = str(e)
    if task is None:
        raise Rejected(reason)
    human = _human_demonstration(task, hand, rng, cfg)
    umi = _umi_execution(task, rng, cfg)
    sim_ts = trajectory_similarity(umi.W_manip[:, :3, 3],
                                   human.contact_centre[human.grasp_index : human.release_index + 1])
    if sim_ts < cfg.similarity_threshold:
        raise Rejected(f"pair similarity {sim_ts:.3f} below {cfg.similarity_threshold}")
    return _assemble(obj, demo, viewpoint, episode_id, seed, cfg, task, hand, human, umi, sim_ts, mass)


@dataclass
class _HumanDemo:
    """The human side of a take, noise-free: wrist poses, articulation, surface, skeleton, contact centre."""

    wrist: np.ndarray  # (N_h, 4, 4)
    articulation: list[HandPose]
    object_poses: np.ndarray  # (N_h, 4, 4)
    points: np.ndarray  # (N_h, M_h, 3)
    keypoints: np.ndarray  # (N_h, 21, 3)
    contact_centre: np.ndarray  # (N_h, 3)
    grasp_index: int
    release_index: int


def _human_demonstration(task: _Task, hand: HandModel, rng: np.random.Generator, cfg: GeneratorConfig) -> _HumanDemo:
    """Reach (fingers closing over its last quarter) → the manipulation, with the object slipping in
    the hand → release → retreat, at ``FPS``. Draws from ``rng`` in a fixed order (a revision's bytes)."""
    O1, O2, O_path, hg, c_obj = task.O1, task.O2, task.O_path, task.hand_grasp, task.contact_obj
    n_m = len(O_path)
    slip_p = np.linspace(0, 1, n_m)[:, None] * rng.normal(size=3) * cfg.slip_max_mm / 1000 / np.sqrt(3)
    slip_r = np.linspace(0, 1, n_m)[:, None] * rng.normal(size=3) * np.radians(cfg.slip_max_deg) / np.sqrt(3)
    # the object slips in the hand: hand pose = object pose · (slip⁻¹) · T_obj_hand
    H_manip = np.stack([
        O_path[i] @ invert_pose(make_pose(axis_angle_to_matrix(slip_r[i]), slip_p[i])) @ hg.T_obj_hand
        for i in range(n_m)
    ])
    t_reach, t_release, t_retreat = rng.uniform(0.7, 1.0), 0.3, rng.uniform(0.5, 0.7)
    n_reach = int(round(t_reach * FPS))
    n_rel = int(round(t_release * FPS))
    n_ret = int(round(t_retreat * FPS))
    H0 = H_manip[0]
    palm_dir = -H0[:3, 2]  # palm normal (−z of the hand frame) in the world
    reach_start = H0.copy()
    reach_start[:3, 3] = H0[:3, 3] - 0.18 * normalize(palm_dir) + [0, 0, 0.12]
    reach_start[:3, :3] = axis_angle_to_matrix(rng.normal(size=3) * 0.15) @ H0[:3, :3]
    open_p = open_pose(hg.grasp_type)
    frames_pose: list[np.ndarray] = []
    frames_art: list[HandPose] = []
    for i in range(n_reach):
        s = float(min_jerk(np.array((i + 1) / n_reach)))
        frames_pose.append(interpolate_pose(reach_start, H0, s))
        close = float(np.clip((s - 0.75) / 0.25, 0, 1))  # fingers close from ~75 % of the reach
        frames_art.append(HandPose.interpolate(open_p, hg.pose, close))
    hand_grasp_index = len(frames_pose)
    for i in range(n_m):
        frames_pose.append(H_manip[i])
        frames_art.append(hg.pose)
    hand_release_index = len(frames_pose) - 1
    Hn = H_manip[-1]
    retreat_end = Hn.copy()
    retreat_end[:3, 3] = Hn[:3, 3] - 0.15 * normalize(-Hn[:3, 2]) + [0, 0, 0.10]
    for i in range(n_rel):
        frames_pose.append(Hn)
        frames_art.append(HandPose.interpolate(hg.pose, open_p, (i + 1) / n_rel))
    for i in range(n_ret):
        s = float(min_jerk(np.array((i + 1) / n_ret)))
        frames_pose.append(interpolate_pose(Hn, retreat_end, s))
        frames_art.append(open_p)
    N_h = len(frames_pose)
    wrist = np.stack(frames_pose)
    obj_poses = np.concatenate([np.repeat(O1[None], n_reach, 0), O_path, np.repeat(O2[None], n_rel + n_ret, 0)])
    true_pts = np.stack([transform_points(wrist[i], hand.points(frames_art[i])) for i in range(N_h)])
    true_kp = np.stack([transform_points(wrist[i], hand.joints(frames_art[i])) for i in range(N_h)])
    c_hand_local = transform_points(invert_pose(hg.T_obj_hand), c_obj[None])[0]  # contact centre in the hand frame
    contact_centre = transform_points(wrist, np.repeat(c_hand_local[None, None], N_h, 0))[:, 0]
    return _HumanDemo(wrist, frames_art, obj_poses, true_pts, true_kp, contact_centre, hand_grasp_index,
                      hand_release_index)


@dataclass
class _UmiDemo:
    """The paired UMI side of a take: its TCP poses over approach, manipulation and retreat."""

    poses: np.ndarray  # (N_g, 4, 4)
    timestamps: np.ndarray
    width: np.ndarray
    W_manip: np.ndarray  # the manipulation part of ``poses``
    grasp_index: int
    release_index: int


def _umi_execution(task: _Task, rng: np.random.Generator, cfg: GeneratorConfig) -> _UmiDemo:
    """The operator replays the object path at their own pace (time warp) with small path deviations,
    starting at the grasp and placing where the hand placed; 5 frames of approach and of retreat."""
    O2, t_obj, O_path, grasp = task.O2, task.t_obj, task.O_path, task.grasp
    W1 = task.O1 @ grasp.T_obj_tcp
    speed = rng.uniform(*cfg.umi_speed_range)
    t_umi_manip = time_warp(t_obj, rng, speed)
    n_umi = int(np.floor(t_umi_manip[-1] * FPS)) + 1
    t_grid = np.arange(n_umi) / FPS
    # resample the object path onto the UMI operator's clock: object pose at UMI time τ
    O_umi = resample_poses(t_umi_manip, O_path, t_grid)
    W_umi = deviate_poses(O_umi @ grasp.T_obj_tcp, rng, cfg.umi_sigma_pos, cfg.umi_sigma_rot_deg)
    W_umi[-1] = O2 @ grasp.T_obj_tcp  # placement agrees with the hand demo (the paper's pair filter)
    W_umi[0] = W1
    n_app, n_back = 5, 5
    approach = np.stack([_pregrasp(W1, 0.08 * (1 - (i + 1) / n_app)) for i in range(n_app)])
    back = np.stack([_pregrasp(W_umi[-1], 0.08 * (i + 1) / n_back) for i in range(n_back)])
    G = np.concatenate([approach[:-1], W_umi, back])
    grasp_index = n_app - 1
    width = np.concatenate([np.full(n_app - 1, UMI.max_width), np.full(len(W_umi), grasp.width),
                            np.full(n_back, UMI.max_width)])
    return _UmiDemo(G, np.arange(len(G)) / FPS, width, W_umi, grasp_index, grasp_index + len(W_umi) - 1)


def _observe(obj: ObjectAsset, human: _HumanDemo, hand: HandModel, task: _Task, viewpoint: str, seed: int,
             cfg: GeneratorConfig) -> tuple[dict[str, np.ndarray], float]:
    """What the capture reports from the viewpoint's camera — the hand estimator's noisy surface and
    skeleton (worse under occlusion, adult-shaped for children), 2-D object tracks, contact maps — and
    the mean occlusion of the hand."""
    cam = CAMERAS[viewpoint]
    K, T_wc = cam.K(), cam.T_world_cam()
    N_h = len(human.wrist)
    obj_pts_world = np.stack([transform_points(human.object_poses[i], obj.points[::8]) for i in range(N_h)])
    occl = np.array([occlusion_fraction(human.keypoints[i], obj_pts_world[i], K, T_wc) for i in range(N_h)])
    scale_ratio = 1.0
    if hand.scale < MIN_ADULT_SCALE:  # estimator trained on adult MANO shapes
        scale_ratio = MIN_ADULT_SCALE / hand.scale
    point_joint = _point_joint_map(hand, human.articulation[human.grasp_index])
    obs_pts, obs_kp, valid = observe_hand(human.points, human.keypoints, point_joint, human.wrist, occl, T_wc,
                                          np.random.default_rng(derive_seed(seed, "estimator")),
                                          EstimatorNoise(), scale_ratio)
    obs_kp = obs_kp.astype(np.float32)
    hand_fields = {"hand_points": obs_pts.astype(np.float16)}
    if cfg.compact_hand:  # the points as the file stores them, so the contact maps read what methods will
        point_joint = point_joint.astype(np.int8)
        obs_pts = quantize_hand_points(obs_pts, obs_kp, point_joint)
        hand_fields = {"hand_points": obs_pts, "hand_point_joint": point_joint}
    track_ids = np.sort(np.random.default_rng(derive_seed(seed, "tracks")).choice(
        len(obj.points), cfg.track_points, replace=False))
    tracks, vis = track_points(obj.points, obj.normals, track_ids, human.object_poses, human.points, K, T_wc,
                               np.random.default_rng(derive_seed(seed, "tracker")), draws=cfg.tracker_draws)
    O1, O2 = task.O1, task.O2
    if cfg.object_pose_observation == "tracked":
        O1, O2 = _tracked_object_poses(obj_pts_world, human, K, T_wc, task, seed)
    depth = {}
    track_dtype = np.float16 if cfg.compact_tracks else np.float32
    if cfg.track_depth:
        depth["object_tracks_depth"] = _track_depths(obj, human, tracks, K, T_wc, seed).astype(track_dtype)
    return {
        "object_pose_start": O1,
        "object_pose_end": O2,
        **hand_fields,
        "hand_keypoints": obs_kp,
        "hand_valid": valid,
        "camera_K": K,
        "camera_T_world_cam": T_wc,
        "camera_image_size": np.array([cam.width, cam.height], dtype=np.int32),
        "object_track_ids": track_ids.astype(np.int32),
        "object_tracks_2d": tracks.astype(track_dtype),
        "track_visibility": vis,
        **depth,
        "contact_map_start": contact_map(transform_points(O1, obj.points),
                                         obs_pts[human.grasp_index]).astype(np.float32),
        "contact_map_end": contact_map(transform_points(O2, obj.points),
                                       obs_pts[human.release_index]).astype(np.float32),
    }, float(occl.mean())


def _track_depths(obj: ObjectAsset, human: _HumanDemo, tracks: np.ndarray, K: np.ndarray, T_wc: np.ndarray,
                  seed: int) -> np.ndarray:
    """(N_h, K) the depth camera's reading at each track's reported pixel, NaN off the object."""
    rng = np.random.default_rng(derive_seed(seed, "depth_camera"))
    z0 = float((invert_pose(T_wc) @ np.append(human.object_poses[0][:3, 3], 1.0))[2])
    radius = splat_radius_px(obj.points, K, z0)
    return np.stack([depth_at_pixels(tracks[i], transform_points(human.object_poses[i], obj.points), human.points[i],
                                     K, T_wc, TABLE_TOP_Z, radius, rng, DepthNoise()) for i in range(len(tracks))])


def _tracked_object_poses(obj_pts_world: np.ndarray, human: _HumanDemo, K: np.ndarray, T_wc: np.ndarray,
                          task: _Task, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) object poses as the pose tracker reports them: the start registered on the first
    frame, the end after the tracker followed the object through the manipulation, with the error
    grown by the share of the object the hand hid from the camera meanwhile."""
    def hidden(i: int) -> float:  # share of the object's points behind the hand
        return occlusion_fraction(obj_pts_world[i], human.points[i][::4], K, T_wc, radius_px=6.0)

    hold = range(human.grasp_index, human.release_index + 1)
    occ_end = float(np.mean([hidden(i) for i in hold]))
    rng = np.random.default_rng(derive_seed(seed, "pose_tracker"))
    noise = PoseTrackerNoise()
    return (observe_object_pose(task.O1, T_wc, hidden(0), rng, noise),
            observe_object_pose(task.O2, T_wc, occ_end, rng, noise))


def _assemble(obj: ObjectAsset, demo: Demonstrator, viewpoint: str, episode_id: str, seed: int,
              cfg: GeneratorConfig, task: _Task, hand: HandModel, human: _HumanDemo, umi: _UmiDemo,
              sim_ts: float, mass: float) -> Episode:
    """The stored episode: observations, the paired UMI trajectory, truth, attributes, diagnostics."""
    O1, O2, O_path = task.O1, task.O2, task.O_path
    observed, occlusion_mean = _observe(obj, human, hand, task, viewpoint, seed, cfg)
    arrays = {
        "object_points": obj.points.astype(np.float32),
        "object_normals": obj.normals.astype(np.float32),
        "object_pose_start": observed.pop("object_pose_start"),
        "object_pose_end": observed.pop("object_pose_end"),
        "hand_timestamps": np.arange(len(human.wrist)) / FPS,
        **observed,
        "gripper_timestamps": umi.timestamps,
        "gripper_poses": umi.poses,
        "gripper_width": umi.width,
    }
    truth = {
        "hand_keypoints": human.keypoints.astype(np.float32),
        "wrist_poses": human.wrist,
        "hand_contact_centre": human.contact_centre,
        "object_poses": human.object_poses,
    }
    if cfg.object_pose_observation == "tracked":
        truth.update(object_pose_start=O1, object_pose_end=O2)
    attrs = {
        "episode_id": episode_id,
        "object_id": obj.object_id,
        "category": obj.category,
        "hand_side": demo.side,
        "demonstrator": demo.group,
        "demonstrator_id": demo.id,
        "hand_scale": float(hand.scale),
        "viewpoint": viewpoint,
        "hand_grasp_index": int(human.grasp_index),
        "hand_release_index": int(human.release_index),
        "grasp_index": int(umi.grasp_index),
        "release_index": int(umi.release_index),
        "grasp_type": task.hand_grasp.grasp_type,
        "pair_similarity": float(sim_ts),
    }
    extra = {
        "motion": task.kind,
        "rotation_deg": float(np.degrees(geodesic_angle(O1[:3, :3], O2[:3, :3]))),
        "rotation_path_deg": float(np.degrees(np.sum(geodesic_angle(O_path[:-1, :3, :3], O_path[1:, :3, :3])))),
        "arm_hint": task.arm,
        "family": obj.family,
        "mass_kg": mass,
        "grasp_width": float(task.grasp.width),
        "seed": int(seed),
        "occlusion_mean": occlusion_mean,
        "fingers_touching": list(task.hand_grasp.touching),
    }
    return Episode(arrays=arrays, truth=truth, attrs=attrs, extra=extra)


def _point_joint_map(hand: HandModel, pose) -> np.ndarray:
    """Each surface point → the nearest joint (so estimator noise moves skin with its bone)."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(hand.joints(pose)).query(hand.points(pose))
    return idx
