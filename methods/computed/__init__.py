"""``computed``: the paper's "Computed" variant (appendix "Details for the Computed Variant").

No learning: the object's pose sequence is induced from the hand, the gripper is asked to
reproduce it.

1. Object pose induction: O_t = C_t · C_1⁻¹ · O_1, where C_t is the hand contact pose. We take
   C_t · C_1⁻¹ as the Kabsch transform of the observed hand points around the contact region
   between the grasp frame and frame t (the stable-grasp prior).
2. Boundary poses: K antipodal candidates (our GraspNet stand-in, :mod:`h2g_bench.grasping`) on the
   object at the start and at the terminal frame, scored by (i) contact-region consistency with the
   demonstrated contact map, (ii) alignment of the approach axis with the palm normal at the
   contact centre, (iii) grasp quality; the best candidate that clears the table is kept.
3. Positions: the shared pipeline — contact centres as initialisation, Eq. 3 at both keyframes,
   Eq. 4 smoothing (:mod:`h2g_bench.methods.common.position`).
4. Orientations: SLERP between the boundary orientations, then the intermediate frames are refined
   by angular smoothness + the tracking loss (the object pose implied by the gripper under the mean
   boundary relative transform must follow O_t); positions stay fixed during this step (the paper
   optimises jointly; fixing the already-optimised positions keeps it tractable on a CPU).
5. IK feasibility: Eq. 5 (shared).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from h2g_bench.batched_map import batched_map
from h2g_bench.data.schema import Demo
from h2g_bench.geometry import (
    axis_angle_to_matrix,
    canonical_grasp,
    geodesic_angle,
    invert_pose,
    make_pose,
    matrix_to_axis_angle,
    slerp,
    transform_points,
)
from h2g_bench.grasping import Grasp, sample_antipodal, table_feasible_grasps
from h2g_bench.manipulation import detect_grasp_window, induced_object_poses
from h2g_bench.methods.common.hand import palm_normal
from h2g_bench.methods.common.position import (
    CONTACT_MAP_TAU,
    contact_centres,
    contact_vertices,
    finalize_plan,
    optimize_grasp_position,
    smooth_trajectory,
)
from h2g_bench.plan import GripperPlan, PlanError
from h2g_bench.registry import BaseMethod, MethodConfig, register_method
from h2g_bench.sdf import shared_sdf


@dataclass
class ComputedConfig(MethodConfig):
    n_candidates: int = 200
    w_contact: float = 1.0
    w_orient: float = 1.0
    w_quality: float = 0.3
    lam_track_ori: float = 0.5
    lam_smooth_ori: float = 5.0
    max_refine_iters: int = 60


def score_grasps(grasps: list[Grasp], T_world_obj: np.ndarray, obj_points: np.ndarray, cmap: np.ndarray,
                 palm_n: np.ndarray, cfg: ComputedConfig) -> np.ndarray:
    valid = obj_points[cmap > CONTACT_MAP_TAU]
    scores = np.full(len(grasps), -np.inf)
    if not len(grasps):
        return scores
    from scipy.spatial import cKDTree

    tree = cKDTree(obj_points)
    for i, g in enumerate(grasps):
        W = T_world_obj @ g.T_obj_tcp
        # (i) contact-region consistency: demonstrated contact likelihood under the two fingertips
        idx = tree.query_ball_point(g.contacts, r=0.01)
        near = np.unique(np.concatenate([np.asarray(j, dtype=int) for j in idx])) if idx is not None else []
        consistency = float(cmap[near].mean()) if len(near) else 0.0
        if len(valid):
            gap = np.min(np.linalg.norm(valid - g.T_obj_tcp[:3, 3], axis=1))
            consistency = 0.5 * consistency + 0.5 * float(np.exp(-gap / 0.02))
        # (ii) approach axis vs the palm normal (world)
        align = float(np.dot(W[:3, 2], palm_n))
        scores[i] = cfg.w_contact * consistency + cfg.w_orient * align + cfg.w_quality * g.quality
    return scores


@register_method("computed")
class ComputedMethod(BaseMethod):
    """The paper's Computed variant: hand-induced object motion + sampled boundary grasps + SLERP."""

    config_class = ComputedConfig

    def plan(self, demo: Demo, *, rng: np.random.Generator) -> GripperPlan:
        cfg: ComputedConfig = self.config
        if demo.mesh is None:
            raise PlanError("computed needs the object mesh")
        H = np.asarray(demo.hand_points, dtype=float)
        kp = np.asarray(demo.hand_keypoints, dtype=float)
        O1, ON = demo.object_pose_start, demo.object_pose_end
        obj = np.asarray(demo.object_points, dtype=float)
        g0, g1 = detect_grasp_window(H, obj, O1, ON)
        verts = contact_vertices(H[g0], transform_points(O1, obj))
        if len(verts) < 3:
            raise PlanError("no hand–object contact found at the grasp frame")
        centre0 = H[g0, verts].mean(0)
        region = np.flatnonzero(np.linalg.norm(H[g0] - centre0, axis=1) < 0.04)
        O_t = induced_object_poses(H, O1, g0, g1, region)
        O_t[-1] = ON
        centres = contact_centres(H[g0 : g1 + 1], verts)

        # -- boundary poses -----------------------------------------------------------------
        sdf = shared_sdf(demo.mesh)
        cands = sample_antipodal(demo.mesh, rng, sdf=sdf, n_points=cfg.n_candidates // 8, n_approach=8)
        if not cands:
            raise PlanError("no antipodal grasp found on the object")
        bounds = []
        for T_obj, cmap, k, c in ((O1, demo.contact_map_start, g0, centres[0]),
                                  (ON, demo.contact_map_end, g1, centres[-1])):
            ok = table_feasible_grasps(T_obj, cands)  # approach from above/side, fingers above the table
            s = score_grasps(ok, T_obj, obj, np.asarray(cmap, float), palm_normal(kp[k], c), cfg)
            if not np.isfinite(s).any():
                raise PlanError("no candidate grasp clears the table")
            bounds.append((ok[int(np.argmax(s))], T_obj))
        (gs, _), (ge, _) = bounds
        Ws, We = O1 @ gs.T_obj_tcp, ON @ ge.T_obj_tcp
        We[:3, :3] = canonical_grasp(Ws[:3, :3], We[:3, :3])

        # -- positions: Eq. 3 at both keyframes, Eq. 4 in between ------------------------------
        vs = transform_points(O1, obj[np.asarray(demo.contact_map_start) > CONTACT_MAP_TAU])
        ve = transform_points(ON, obj[np.asarray(demo.contact_map_end) > CONTACT_MAP_TAU])
        Ws = optimize_grasp_position(Ws, vs, sdf, O1, width=gs.width).pose
        We = optimize_grasp_position(We, ve, sdf, ON, width=ge.width).pose
        x0 = centres.copy()
        x0 += np.linspace(0, 1, len(x0))[:, None] * (We[:3, 3] - centres[-1]) + \
            np.linspace(1, 0, len(x0))[:, None] * (Ws[:3, 3] - centres[0])
        pos = smooth_trajectory(x0, Ws[:3, 3], We[:3, 3])

        # -- orientations: SLERP, then smoothness + object tracking ------------------------
        n = len(pos)
        s = np.linspace(0, 1, n)
        R_init = np.stack([slerp(Ws[:3, :3], We[:3, :3], si) for si in s])
        rel_s = invert_pose(O1) @ Ws  # gripper in the object frame at the boundaries
        rel_e = invert_pose(ON) @ We
        R_rel = slerp(rel_s[:3, :3], rel_e[:3, :3], 0.5)
        d_rel = 0.5 * (rel_s[:3, 3] + rel_e[:3, 3])
        R = self._refine(R_init, pos, O_t, R_rel, d_rel, cfg) if n > 2 else R_init
        P = make_pose(R, pos)

        # -- IK feasibility (Eq. 5) on the arm the executor would pick --------------------------
        t = np.asarray(demo.hand_timestamps, dtype=float)[g0 : g1 + 1]
        return finalize_plan(P, t, rng)

    @staticmethod
    def _refine(R0: np.ndarray, pos: np.ndarray, O_t: np.ndarray, R_rel: np.ndarray, d_rel: np.ndarray,
                cfg: ComputedConfig) -> np.ndarray:
        n = len(R0)
        free = slice(1, n - 1)

        def unpack(X: np.ndarray) -> np.ndarray:
            """(B, 3·(n−2)) rotation vectors → (B, n, 3, 3): the free frames turned, the ends kept."""
            R = np.broadcast_to(R0, (len(X), *R0.shape)).copy()
            R[:, free] = axis_angle_to_matrix(X.reshape(len(X), -1, 3)) @ R0[free]
            return R

        def losses(X: np.ndarray) -> np.ndarray:
            """The objective at each row of X. Evaluated row by row or batched, the same bits: the
            finite-difference gradient evaluates all its points in one call (:func:`batched_map`)."""
            B = len(X)
            R = unpack(X)
            logs = matrix_to_axis_angle(np.swapaxes(R[:, :-1], -1, -2) @ R[:, 1:])
            smooth = np.sum(((logs[:, :-1] - logs[:, 1:]) ** 2).reshape(B, -1), axis=1)
            Ro = R[:, free] @ R_rel.T
            t_o = pos[free] - np.einsum("bnij,j->bni", R[:, free], d_rel)
            track = np.sum(((O_t[free, :3, 3] - t_o) ** 2).reshape(B, -1), axis=1) + cfg.lam_track_ori * np.sum(
                geodesic_angle(O_t[free, :3, :3], Ro) ** 2, axis=1)
            return cfg.lam_smooth_ori * smooth + track

        def loss(x: np.ndarray) -> float:
            return float(losses(x[None])[0])

        x0 = np.zeros(3 * (n - 2))
        res = minimize(loss, x0, method="L-BFGS-B",
                       options={"maxiter": cfg.max_refine_iters, "workers": batched_map(losses)})
        return unpack((res.x if res.fun <= loss(x0) else x0)[None])[0]
