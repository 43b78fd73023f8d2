"""``retarget``: Phantom's rule-based hand → gripper retargeting (Lepert et al. 2025).

From the 21 observed hand keypoints of every frame (reference ``baseline-methods.md`` §10, the
default "constrained" model of ``phantom/hand.py``):

1. grasp plane = least-squares plane through the thumb IP and tip and the index MCP → tip, its
   normal oriented so that n · (index MCP − pinky MCP) ≤ 0;
2. grasp point = midpoint of the thumb and index tips projected onto the plane shifted 1 cm along
   the normal, pulled back 1.5 cm along the approach axis;
3. orientation: z = −(wrist − thumb MCP) projected on the plane, x = n × z (the closing axis,
   thumb → index, in the grasp plane), y = z × x, and a −10° pitch (Phantom's Rz(90°) only maps
   this frame to its Robotiq convention, which closes along y);
4. width = ‖thumb tip − index tip‖; the gripper is closed between the first and last frame whose
   width is below min + 0.2·(max − min).
Smoothing: Phantom fits a Gaussian process (RBF, length scale 1 frame at 30 fps) to positions and
Gaussian-weighted SLERP (σ = 10 frames) to rotations; our sequences are 10 fps, so the same time
constants become a Gaussian filter of σ = 1/3 frame on positions (kept at 0.5) and σ ≈ 3.3 frames on
rotations.

The paper excludes rule-based retargeting from its comparison because it fails on non-pinch grasps
(its Fig. 4); the suite keeps it as a reference row so that claim can be measured.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from h2g_bench.data.schema import Demo
from h2g_bench.geometry import (
    axis_angle_to_matrix,
    make_pose,
    matrix_to_axis_angle,
    normalize,
    rot_y,
)
from h2g_bench.plan import GripperPlan, PlanError
from h2g_bench.registry import BaseMethod, register_method

# MANO order (the dataset's) → OpenPose order (Phantom's: 0 wrist, 1–4 thumb, 5–8 index, ...)
MANO_TO_OPENPOSE = [0, 13, 14, 15, 16, 1, 2, 3, 17, 4, 5, 6, 18, 10, 11, 12, 19, 7, 8, 9, 20]
POS_SIGMA_FRAMES = 0.5
ROT_SIGMA_FRAMES = 10.0 / 3.0


def retarget_frame(v: np.ndarray) -> tuple[np.ndarray, float]:
    """OpenPose-order keypoints (21, 3) → (TCP pose 4×4, width)."""
    pts = v[3:9]
    c = pts.mean(0)
    n = np.linalg.svd(pts - c)[2][-1]
    if np.dot(n, v[5] - v[17]) > 0:
        n = -n

    def proj(p, shift=0.0):
        q = p - np.dot(p - c, n) * n
        return q + shift * n

    point = 0.5 * (proj(v[4], 0.01) + proj(v[8], 0.01))
    palm_axis = proj(v[0]) - proj(v[1])
    z = -normalize(palm_axis)
    x = normalize(np.cross(n, z))
    y = normalize(np.cross(z, x))
    z = np.cross(x, y)
    if np.dot(z, palm_axis) > 0:
        x, y, z = -x, -y, -z
    R = np.stack([x, y, z], axis=1)
    if np.linalg.det(R) < 0:
        R[:, 1] = -R[:, 1]
    # Phantom then applies Rz(90°) because its Robotiq frame closes along y; our TCP closes along x
    # (DESIGN §3), which is Phantom's frame before that turn. Its −10° pitch about its final x axis
    # is a pitch about our y axis.
    R = R @ rot_y(np.radians(-10.0))
    point = point - 0.015 * R[:, 2]
    return make_pose(R, point), float(np.linalg.norm(v[4] - v[8]))


def smooth_rotations(R: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian-weighted averaging of rotations in the tangent space of each frame (≈ weighted SLERP)."""
    n = len(R)
    half = int(np.ceil(3 * sigma))
    out = np.empty_like(R)
    for i in range(n):
        lo, hi = max(0, i - half), min(n, i + half + 1)
        w = np.exp(-0.5 * ((np.arange(lo, hi) - i) / sigma) ** 2)
        w /= w.sum()
        logs = matrix_to_axis_angle(np.swapaxes(R[i], -1, -2)[None] @ R[lo:hi])
        out[i] = R[i] @ axis_angle_to_matrix((w[:, None] * logs).sum(0))
    return out


def retarget_sequence(demo: Demo) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed TCP poses (N_h, 4, 4) and apertures (N_h,) of every hand frame (steps 1–4 and the
    smoothing); frames the estimator missed hold the last valid frame. Track2Act's initial actions."""
    kp = np.asarray(demo.hand_keypoints, dtype=float)[:, MANO_TO_OPENPOSE]
    valid = np.asarray(demo.hand_valid, dtype=bool)
    poses, widths = [], []
    last = None
    for i in range(len(kp)):
        if valid[i] or last is None:
            last = retarget_frame(kp[i])
        poses.append(last[0])
        widths.append(last[1])
    P = np.stack(poses)
    P[:, :3, 3] = gaussian_filter1d(P[:, :3, 3], POS_SIGMA_FRAMES, axis=0, mode="nearest")
    P[:, :3, :3] = smooth_rotations(P[:, :3, :3], ROT_SIGMA_FRAMES)
    return P, np.array(widths)


@register_method("retarget")
class RetargetMethod(BaseMethod):
    """Phantom-style rule-based retargeting from the 21 hand keypoints."""

    def plan(self, demo: Demo, *, rng: np.random.Generator) -> GripperPlan:
        P, w = retarget_sequence(demo)
        thresh = w.min() + 0.2 * (w.max() - w.min())
        below = np.flatnonzero(w < thresh)
        if len(below) < 2:
            raise PlanError("the hand never closes (no frame below the open/close threshold)")
        a, b = below[0], below[-1]
        seg = P[a : b + 1]
        t = np.asarray(demo.hand_timestamps, dtype=float)[a : b + 1]
        return GripperPlan(poses=seg, timestamps=t, closed=np.ones(len(seg), dtype=bool), arm="auto",
                           grasp_pose=seg[0], width=np.minimum(w[a : b + 1], thresh))
