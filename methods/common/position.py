"""The paper's position pipeline (Eqs. 3–5 and appendix "Optimization of Position Sequence").

Shared by CosmoH2G, its Direct/Computed variants and the optimisation baselines; one
implementation each:

- :func:`contact_vertices` / :func:`contact_centres` — the hand contact region (hand points closer
  than a threshold to the object, appendix Eq. for d^h) and its centroid per frame. The contact set
  is found where the object pose is known (the grasp frame, object at its start pose) and then
  followed through the sequence by vertex index, as MANO-style hand meshes keep their vertex ids.
- :func:`optimize_grasp_position` — Eq. 3: Δt* = argmin L_contact + λ_Δ·‖Δt‖²/3 + λ_pen·L_pen.
- :func:`smooth_trajectory` — Eq. 4: fixed endpoints, λ_smooth·Σ‖x_{i−1} − 2x_i + x_{i+1}‖² +
  λ_ref·Σ min_s ‖x_i − C_ref(s)‖², by alternating closest-point and banded least-squares steps.
- :func:`optimize_ik_feasibility` — Eq. 5 per frame: a* = argmin L_ik(a) + λ_reg‖a − â‖², searched
  along the geodesic from â toward the nearest reachable pose FK(IK(â)).
- :func:`keyframe_positions` — the contact-centre initialisation, Eq. 3 at both keyframes and Eq. 4
  in between, given the orientations at the two keyframes.
- :func:`finalize_plan` — the arm the executor would use, the 180°-symmetric grasp when it avoids IK
  failures, then Eq. 5: the last step of every optimisation-based plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from h2g_bench.geometry import (
    axis_angle_to_matrix,
    make_pose,
    matrix_to_axis_angle,
    tcp_to_keypoints,
    transform_points,
)
from h2g_bench.grasping import gripper_points
from h2g_bench.grippers import G1, ParallelGripper
from h2g_bench.manipulation import CONTACT_THRESHOLD
from h2g_bench.plan import GripperPlan
from h2g_bench.sdf import GridSDF
from h2g_bench.sim.kinematics import POS_TOL, ROT_TOL, arm_kinematics

CONTACT_MAP_TAU = 0.5  # valid contact points V = {p^o_j | m_j > τ}


# ----------------------------------------------------------------------------- contact centre
def contact_vertices(hand_points: np.ndarray, object_points_world: np.ndarray,
                     threshold: float = CONTACT_THRESHOLD) -> np.ndarray:
    """Indices of the hand points within ``threshold`` of the object (one frame)."""
    d, _ = cKDTree(object_points_world).query(hand_points)
    return np.flatnonzero(d < threshold)


def contact_centres(hand_points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Centroid of the given hand vertices in every frame (N, 3)."""
    return np.asarray(hand_points, dtype=float)[:, vertices].mean(axis=1)


# ----------------------------------------------------------------------------- Eq. 3
@dataclass
class GraspOptResult:
    pose: np.ndarray
    delta: np.ndarray
    objective_before: float
    objective_after: float
    min_signed_distance: float


def grasp_objective(delta: np.ndarray, T: np.ndarray, contacts: np.ndarray, sdf_world, gripper_pts: np.ndarray,
                    lam_reg: float = 1.0, lam_pen: float = 1000.0) -> float:
    """L_contact + λ_Δ·‖Δt‖²/3 + λ_pen·Σ max(0, −d_signed)² (appendix)."""
    Tq = T.copy()
    Tq[:3, 3] = T[:3, 3] + delta
    k = tcp_to_keypoints(Tq)
    pl, pr = k[1], k[2]
    d = (pr - pl) / np.linalg.norm(pr - pl)
    if len(contacts):
        lc = np.min(np.abs((pl - contacts) @ d)) + np.min(np.abs((pr - contacts) @ d))
    else:
        lc = 0.0
    g = transform_points(Tq, gripper_pts)
    pen = np.maximum(0.0, -sdf_world(g))
    return float(lc + lam_reg * np.dot(delta, delta) / 3.0 + lam_pen * np.sum(pen**2))


def optimize_grasp_position(T: np.ndarray, contact_points_world: np.ndarray, sdf: GridSDF, T_world_obj: np.ndarray,
                            width: float = 0.06, gripper: ParallelGripper = G1, lam_reg: float = 1.0,
                            lam_pen: float = 1000.0) -> GraspOptResult:
    """Eq. 3 at one keyframe: translate the gripper so its fingers align with the contact region
    without penetrating the object. The orientation is kept (it comes from Stage I/II)."""
    T_obj_world = np.linalg.inv(T_world_obj)

    def sdf_world(p):
        return sdf(transform_points(T_obj_world, p))

    fingers, palm = gripper_points(width, gripper, open_margin=0.0)
    pts = np.concatenate([fingers, palm])

    def f(x):
        return grasp_objective(x, T, contact_points_world, sdf_world, pts, lam_reg, lam_pen)

    before = f(np.zeros(3))
    best = minimize(f, np.zeros(3), method="Powell", options={"xtol": 1e-4, "ftol": 1e-8, "maxfev": 600})
    delta = best.x if best.fun < before else np.zeros(3)
    Tq = T.copy()
    Tq[:3, 3] += delta
    return GraspOptResult(Tq, delta, before, f(delta), float(np.min(sdf_world(transform_points(Tq, pts)))))


# ----------------------------------------------------------------------------- Eq. 4
def _closest_on_polyline(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    t = np.clip(np.einsum("ijk,jk->ij", points[:, None] - a[None], ab) / L2, 0, 1)
    proj = a[None] + t[..., None] * ab[None]
    d = np.linalg.norm(points[:, None] - proj, axis=2)
    return proj[np.arange(len(points)), np.argmin(d, axis=1)]


def smoothing_objective(x: np.ndarray, ref: np.ndarray, lam_smooth: float, lam_ref: float) -> float:
    acc = x[:-2] - 2 * x[1:-1] + x[2:]
    closest = _closest_on_polyline(x, ref)
    return float(lam_smooth * np.sum(acc**2) + lam_ref * np.sum((x - closest) ** 2))


def smooth_trajectory(x0: np.ndarray, start: np.ndarray | None = None, end: np.ndarray | None = None,
                      lam_smooth: float = 10.0, lam_ref: float = 1.0, iters: int = 8) -> np.ndarray:
    """Eq. 4 with fixed endpoints; C_ref is the polyline through the initial positions."""
    x0 = np.asarray(x0, dtype=float)
    n = len(x0)
    ref = x0.copy()
    x = x0.copy()
    if start is not None:
        x[0] = start
    if end is not None:
        x[-1] = end
    if n < 3:
        return x
    # second-difference operator on the free interior points
    D = np.zeros((n - 2, n))
    for i in range(n - 2):
        D[i, i : i + 3] = [1, -2, 1]
    Df, Db = D[:, 1:-1], D[:, [0, -1]]
    A = lam_smooth * Df.T @ Df + lam_ref * np.eye(n - 2)
    for _ in range(iters):
        c = _closest_on_polyline(x, ref)[1:-1]
        rhs = lam_ref * c - lam_smooth * Df.T @ (Db @ x[[0, -1]])
        x[1:-1] = np.linalg.solve(A, rhs)
    return x


# ----------------------------------------------------------------------------- Eq. 5
@dataclass
class IKOptResult:
    poses: np.ndarray
    q: np.ndarray
    reachable: np.ndarray  # per frame: IK of the final pose converged
    moved: np.ndarray  # per frame: the pose was changed


def _ik_loss(kin, T: np.ndarray, q: np.ndarray, lam_ori: float = 0.1) -> float:
    F = kin.fk(q)
    pos = np.sum((F[:3, 3] - T[:3, 3]) ** 2)
    ori = np.sum(matrix_to_axis_angle(T[:3, :3].T @ F[:3, :3]) ** 2)
    viol = np.sum(np.maximum(0, q - kin.upper) ** 2 + np.maximum(0, kin.lower - q) ** 2)
    return float(pos + lam_ori * ori + viol)


# The position pipeline's IK solves (the arm choice's checks and Eq. 5's) end once they stall
# (ArmKinematics.ik's stall_iters; 0: run every solve to max_iters). On revision 5's 180 `mini` test
# cases it left SR where it was (computed 47.8 % both ways, DDIM-10 CosmoH2G +0.6 points) and cut
# finalize_plan from 0.35 s to 0.06 s per plan (docs/results.md). On since the revision-5 rebuild, whose
# rows are computed with it; the revision-4 rows (in git history) were computed with 0.
IK_STALL_ITERS = 10


def optimize_ik_feasibility(poses: np.ndarray, arm: str, lam_reg: float = 0.01, lam_ori: float = 0.1,
                            steps: int = 11, rng: np.random.Generator | None = None,
                            stall_iters: int | None = None) -> IKOptResult:
    """Eq. 5 frame by frame (warm-started): reachable frames stay; an unreachable frame moves along
    the geodesic toward FK(IK(â)) to the α ∈ [0, 1] minimising L_ik(a) + λ_reg‖a − â‖².

    ``stall_iters`` (default :data:`IK_STALL_ITERS`) ends each IK solve once it stalls: the line search
    solves 11 poses per frame out of reach, and on those the solver otherwise runs to its last iteration."""
    stall = IK_STALL_ITERS if stall_iters is None else stall_iters
    kin = arm_kinematics(arm)
    rng = rng or np.random.default_rng(0)
    out = np.array(poses, dtype=float, copy=True)
    qs = np.zeros((len(out), len(kin.lower)))
    reach = np.zeros(len(out), dtype=bool)
    moved = np.zeros(len(out), dtype=bool)
    q = None
    for i, A in enumerate(out):
        r = kin.ik(A, q, restarts=4 if q is None else 1, rng=rng, stall_iters=stall)
        if not r.success:
            F = kin.fk(r.q)
            dp = F[:3, 3] - A[:3, 3]
            dr = matrix_to_axis_angle(A[:3, :3].T @ F[:3, :3])
            best = (np.inf, A, r)
            for a in np.linspace(0.0, 1.0, steps):
                Ta = make_pose(A[:3, :3] @ axis_angle_to_matrix(a * dr), A[:3, 3] + a * dp)
                ra = kin.ik(Ta, r.q, restarts=0, max_iters=80, stall_iters=stall)
                reg = np.sum((a * dp) ** 2) + lam_ori * np.sum((a * dr) ** 2)
                loss = _ik_loss(kin, Ta, ra.q, lam_ori) + lam_reg * reg
                if loss < best[0]:
                    best = (loss, Ta, ra)
            _, A2, r = best
            moved[i] = not np.allclose(A2, A)
            out[i] = A2
        qs[i] = r.q
        F = kin.fk(r.q)
        reach[i] = (np.linalg.norm(F[:3, 3] - out[i][:3, 3]) < POS_TOL
                    and np.linalg.norm(matrix_to_axis_angle(out[i][:3, :3].T @ F[:3, :3])) < ROT_TOL)
        q = r.q
    return IKOptResult(out, qs, reach, moved)


# ----------------------------------------------------------------------------- the whole position step
def grasp_width(T: np.ndarray, object_points_world: np.ndarray, slab: float = 0.02, margin: float = 0.01,
                gripper: ParallelGripper = G1) -> float:
    """Opening that spans the object between the fingers of TCP pose ``T`` (for the Eq. 3 gripper body)."""
    local = transform_points(np.linalg.inv(T), object_points_world)
    sel = (np.abs(local[:, 1]) < slab) & (np.abs(local[:, 2]) < slab)
    if sel.sum() < 2:
        return gripper.max_width
    return float(np.clip(np.ptp(local[sel, 0]) + margin, 0.01, gripper.max_width))


def keyframe_positions(centres: np.ndarray, R_start: np.ndarray, R_end: np.ndarray, sdf: GridSDF,
                       pose_start: np.ndarray, pose_end: np.ndarray, object_points: np.ndarray,
                       contacts_start: np.ndarray, contacts_end: np.ndarray) -> np.ndarray:
    """Gripper positions (N, 3) over the manipulation from the hand contact centres ``centres`` (N, 3):
    the grasp-region alignment prior, Eq. 3 at the two keyframes (with their orientations), and
    Eq. 4 smoothing of the shifted sequence between the fixed, optimised endpoints."""
    ends = []
    for c, R, T_obj, V in ((centres[0], R_start, pose_start, contacts_start), (centres[-1], R_end, pose_end, contacts_end)):
        W = make_pose(R, c)
        width = grasp_width(W, transform_points(T_obj, object_points))
        ends.append(optimize_grasp_position(W, V, sdf, T_obj, width=width).pose[:3, 3])
    n = len(centres)
    x0 = centres + np.linspace(1, 0, n)[:, None] * (ends[0] - centres[0]) + \
        np.linspace(0, 1, n)[:, None] * (ends[1] - centres[-1])
    return smooth_trajectory(x0, ends[0], ends[1])


def finalize_plan(poses: np.ndarray, timestamps: np.ndarray, rng: np.random.Generator,
                  info: dict | None = None) -> GripperPlan:
    from h2g_bench.sim.executor import choose_arm, flipped

    plan = GripperPlan(poses=poses, timestamps=timestamps, arm="auto", grasp_pose=poses[0])
    arm, flip, _ = choose_arm(plan, rng=rng, stall_iters=IK_STALL_ITERS)
    if flip:
        plan = flipped(plan)
    ik = optimize_ik_feasibility(plan.poses, arm, rng=rng)
    return GripperPlan(poses=ik.poses, timestamps=timestamps, arm=arm, grasp_pose=ik.poses[0],
                       info={**(info or {}), "ik_reachable_share": float(ik.reachable.mean()), "flipped": bool(flip)})
