"""Rotations, rigid transforms and the gripper three-keypoint representation.

Conventions (DESIGN §3): SI units; rotations are 3×3 matrices internally; quaternions are
(w, x, y, z); poses are 4×4 homogeneous matrices ``T_world_frame``. Every function accepts a
single item or a leading batch dimension, so callers never write their own loops.

The TCP frame is gripper-agnostic: z = approach axis, x = closing axis (left → right finger),
y = z × x. The keypoint constants live in :mod:`h2g_bench.grippers` so there is exactly one place
that defines the keypoint geometry.
"""

from __future__ import annotations

import math

import numpy as np

from h2g_bench.grippers import KEYPOINT_FINGER_LENGTH, KEYPOINT_WIDTH

_EPS = 1e-12

# A 180° turn about the TCP approach axis (z): a parallel-jaw grasp is symmetric under it.
FLIP_Z = np.diag([-1.0, -1.0, 1.0])


# ----------------------------------------------------------------------------- rotations
def normalize(v: np.ndarray, axis: int = -1) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.maximum(n, _EPS)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of two float 3-vectors: the same products and differences, so the same bits,
    without np.cross's ~15 µs of axis handling (the generator's grasp search takes ~5,000 a kept episode)."""
    a0, a1, a2 = np.asarray(a, dtype=float).tolist()
    b0, b1, b2 = np.asarray(b, dtype=float).tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def skew(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


def axis_angle_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rodrigues' formula; ``rotvec`` = axis · angle (radians)."""
    rotvec = np.asarray(rotvec, dtype=float)
    theta = np.linalg.norm(rotvec, axis=-1)[..., None, None]
    K = skew(rotvec)
    small = theta < 1e-8
    th = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + a * K + b * (K @ K)


def matrix_to_axis_angle(R: np.ndarray) -> np.ndarray:
    """Log map SO(3) → R³ (axis · angle with angle ∈ [0, π]), stable near 0 and π."""
    return quat_to_axis_angle(matrix_to_quat(R))


def quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    q = normalize(q)
    q = np.where(q[..., :1] < 0, -q, q)  # w ≥ 0 → angle ≤ π
    w = np.clip(q[..., 0], -1.0, 1.0)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    scale = np.where(s < 1e-12, 2.0, angle / np.maximum(s, 1e-12))
    return v * scale[..., None]


def axis_angle_to_quat(rotvec: np.ndarray) -> np.ndarray:
    rotvec = np.asarray(rotvec, dtype=float)
    theta = np.linalg.norm(rotvec, axis=-1)
    half = 0.5 * theta
    k = np.where(theta < 1e-12, 0.5, np.sin(half) / np.maximum(theta, 1e-12))
    return np.concatenate([np.cos(half)[..., None], rotvec * k[..., None]], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(w, x, y, z) → rotation matrix; the quaternion need not be unit length."""
    q = np.asarray(q, dtype=float)
    if q.shape == (4,):
        # one quaternion (every ee_pose step): the same IEEE operations on Python floats, without the
        # ~30 NumPy calls on 0-d arrays (117 → 19 µs measured, 9.5 → 4 µs with normalize inlined), so
        # the bits, and the rows, stay the same. normalize's norm: NumPy sums 4 squares in order.
        w, x, y, z = q.tolist()
        n = math.sqrt(((w * w + x * x) + y * y) + z * z)
        n = _EPS if n < _EPS else n  # np.maximum(n, _EPS), NaN included
        w, x, y, z = w / n, x / n, y / n, z / n
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
    q = normalize(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Rotation matrix → unit quaternion (w, x, y, z) with w ≥ 0 (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    batch = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    q = _shepperd_rows(R, tr) if len(R) < _SHEPPERD_VECTOR_FROM else _shepperd_vector(R, tr)
    q = normalize(q)
    q = np.where(q[:, :1] < 0, -q, q)
    return q.reshape(*batch, 4)


# Below this many matrices the per-matrix loop is faster (fewer NumPy calls: 53 µs for one matrix
# against 170 µs); above it the vectorised branches are (40: 250 → 180 µs; 4,000: 18 → 1.0 ms).
_SHEPPERD_VECTOR_FROM = 16


def _shepperd_rows(R: np.ndarray, tr: np.ndarray) -> np.ndarray:
    q = np.empty((R.shape[0], 4))
    for i, (m, t) in enumerate(zip(R, tr)):
        if t > 0:
            s = 2.0 * np.sqrt(t + 1.0)
            q[i] = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q[i] = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif m[1, 1] > m[2, 2]:
            s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q[i] = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q[i] = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    return q


def _shepperd_vector(R: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """:func:`_shepperd_rows` without the loop, bit for bit: every branch is evaluated for every
    matrix and the one Shepperd's rule picks is kept; each entry is a correctly rounded +, −, ×, ÷
    or √ of the same operands in the same order, so it equals the per-matrix value (tested)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = R.reshape(-1, 9).T
    d21, d02, d10 = m21 - m12, m02 - m20, m10 - m01
    p01, p02, p12 = m01 + m10, m02 + m20, m12 + m21
    q = np.empty((4, len(R), 4))
    with np.errstate(invalid="ignore", divide="ignore"):  # the branches not taken may see √(<0) or ÷0
        for k, (s, num) in enumerate((
            (2.0 * np.sqrt(tr + 1.0), (None, d21, d02, d10)),
            (2.0 * np.sqrt(1.0 + m00 - m11 - m22), (d21, None, p01, p02)),
            (2.0 * np.sqrt(1.0 + m11 - m00 - m22), (d02, p01, None, p12)),
            (2.0 * np.sqrt(1.0 + m22 - m00 - m11), (d10, p02, p12, None)),
        )):
            for c, num_c in enumerate(num):
                q[k, :, c] = 0.25 * s if num_c is None else num_c / s
    branch = np.where(tr > 0, 0, np.where((m00 > m11) & (m00 > m22), 1, np.where(m11 > m22, 2, 3)))
    return q[branch, np.arange(len(R))]


def matrix_to_rot6d(R: np.ndarray) -> np.ndarray:
    """The continuous 6-D representation of Zhou et al. (CVPR 2019): the first two columns."""
    R = np.asarray(R, dtype=float)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def rot6d_to_matrix(d6: np.ndarray) -> np.ndarray:
    d6 = np.asarray(d6, dtype=float)
    a1, a2 = d6[..., :3], d6[..., 3:6]
    b1 = normalize(a1)
    b2 = normalize(a2 - np.sum(b1 * a2, axis=-1, keepdims=True) * b1)
    b3 = np.cross(b1, b2)
    return np.stack([b1, b2, b3], axis=-1)


def project_to_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius) to a 3×3 matrix, via SVD with the reflection fix."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.zeros(U.shape[:-2] + (3,))
    D[..., 0] = 1
    D[..., 1] = 1
    D[..., 2] = d
    return (U * D[..., None, :]) @ Vt


def random_rotation(rng: np.random.Generator, size: int | None = None) -> np.ndarray:
    """Uniform on SO(3) (normalised Gaussian quaternion)."""
    q = rng.normal(size=(4,) if size is None else (size, 4))
    return quat_to_matrix(q)


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# ----------------------------------------------------------------------------- angles
def geodesic_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle (rad, in [0, π]) of the relative rotation Raᵀ·Rb."""
    Ra = np.asarray(Ra, dtype=float)
    Rb = np.asarray(Rb, dtype=float)
    rel = np.swapaxes(Ra, -1, -2) @ Rb
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    # arccos loses precision near 0 and π; atan2 on (|log|) is accurate everywhere.
    sin = np.linalg.norm(
        np.stack([rel[..., 2, 1] - rel[..., 1, 2], rel[..., 0, 2] - rel[..., 2, 0],
                  rel[..., 1, 0] - rel[..., 0, 1]], -1), axis=-1) / 2.0
    return np.arctan2(sin, np.clip(cos, -1.0, 1.0))


def grasp_angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """Angle between two parallel-jaw grasp orientations, minimised over the 180° symmetry about z."""
    return np.minimum(geodesic_angle(Ra, Rb), geodesic_angle(Ra, np.asarray(Rb) @ FLIP_Z))


def canonical_grasp(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Of R and R·FLIP_Z, the one closer to R_ref (used to keep sequences continuous)."""
    Rf = np.asarray(R) @ FLIP_Z
    closer = geodesic_angle(R_ref, R) <= geodesic_angle(R_ref, Rf)
    return np.where(np.asarray(closer)[..., None, None], R, Rf)


# ----------------------------------------------------------------------------- SE(3)
def make_pose(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    R = np.eye(3) if R is None else np.asarray(R, dtype=float)
    t = np.zeros(R.shape[:-2] + (3,)) if t is None else np.asarray(t, dtype=float)
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    return make_pose(Rt, -(Rt @ T[..., :3, 3:4])[..., 0])


def compose(*Ts: np.ndarray) -> np.ndarray:
    out = np.asarray(Ts[0], dtype=float)
    for T in Ts[1:]:
        out = out @ np.asarray(T, dtype=float)
    return out


def transform_points(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply pose(s) (…, 4, 4) to points (…, N, 3)."""
    T = np.asarray(T, dtype=float)
    p = np.asarray(p, dtype=float)
    if T.ndim == 2 and p.ndim >= 2:  # one pose (the generator's hot path): the same product and sum, fewer calls
        return p @ T[:3, :3].T + T[:3, 3]
    return p @ np.swapaxes(T[..., :3, :3], -1, -2) + T[..., None, :3, 3]


def slerp(Ra: np.ndarray, Rb: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Geodesic interpolation Ra·exp(s·log(Raᵀ Rb)); ``s`` may be an array of fractions."""
    s = np.asarray(s, dtype=float)
    rel = matrix_to_axis_angle(np.swapaxes(Ra, -1, -2) @ Rb)
    return np.asarray(Ra) @ axis_angle_to_matrix(s[..., None] * rel)


def interpolate_pose(Ta: np.ndarray, Tb: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Linear in translation, SLERP in rotation."""
    s = np.asarray(s, dtype=float)
    R = slerp(Ta[:3, :3], Tb[:3, :3], s)
    t = (1 - s)[..., None] * Ta[:3, 3] + s[..., None] * Tb[:3, 3]
    return make_pose(R, t)


def pose_to_pos_quat(T: np.ndarray) -> np.ndarray:
    """(…, 4, 4) → (…, 7) as [x, y, z, qw, qx, qy, qz]."""
    T = np.asarray(T, dtype=float)
    return np.concatenate([T[..., :3, 3], matrix_to_quat(T[..., :3, :3])], axis=-1)


def pos_quat_to_pose(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return make_pose(quat_to_matrix(v[..., 3:7]), v[..., :3])


def is_rotation(R: np.ndarray, tol: float = 1e-6) -> bool:
    R = np.asarray(R, dtype=float)
    eye = np.swapaxes(R, -1, -2) @ R
    return bool(np.all(np.abs(eye - np.eye(3)) < tol) and np.all(np.abs(np.linalg.det(R) - 1) < tol))


def is_pose(T: np.ndarray, tol: float = 1e-6) -> bool:
    T = np.asarray(T, dtype=float)
    if T.shape[-2:] != (4, 4) or not np.all(np.isfinite(T)):
        return False
    bottom_ok = np.all(np.abs(T[..., 3, :] - np.array([0, 0, 0, 1.0])) < tol)
    return bool(bottom_ok and is_rotation(T[..., :3, :3], tol))


# ----------------------------------------------------------------------------- Kabsch
def kabsch(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Least-squares rigid transform T with T·src ≈ dst (Kabsch/Umeyama without scale).

    The reflection fix (det = −1 → flip the smallest singular direction) guarantees a proper
    rotation even for degenerate or noisy point sets.
    """
    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3:
        raise ValueError(f"kabsch needs two (N, 3) arrays of equal shape, got {src.shape} and {dst.shape}")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=float)
    w = w / max(w.sum(), _EPS)
    mu_s = (w[:, None] * src).sum(0)
    mu_d = (w[:, None] * dst).sum(0)
    H = (w[:, None] * (src - mu_s)).T @ (dst - mu_d)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    D = np.diag([1.0, 1.0, d if d != 0 else 1.0])
    R = Vt.T @ D @ U.T
    return make_pose(R, mu_d - R @ mu_s)


# ----------------------------------------------------------------------------- keypoints
def canonical_keypoints(
    finger_length: float = KEYPOINT_FINGER_LENGTH, width: float = KEYPOINT_WIDTH
) -> np.ndarray:
    """The three keypoints [c, l, r] in the TCP frame (3, 3)."""
    return np.array(
        [[0.0, 0.0, -finger_length], [-width / 2, 0.0, 0.0], [width / 2, 0.0, 0.0]]
    )


def tcp_to_keypoints(T: np.ndarray) -> np.ndarray:
    """TCP pose(s) (…, 4, 4) → keypoints (…, 3, 3) ordered [c, l, r] (DESIGN §3)."""
    return transform_points(T, canonical_keypoints())


def keypoints_to_tcp(k: np.ndarray, robust: bool = True) -> np.ndarray:
    """Keypoints (…, 3, 3) [c, l, r] → TCP pose(s) with a proper rotation.

    With ``robust`` the pose is the Kabsch fit of the canonical triplet, which is what noisy
    network outputs need; without it, the closed-form Gram–Schmidt recovery of DESIGN §3.
    Both agree exactly on noise-free keypoints.
    """
    k = np.asarray(k, dtype=float)
    if k.shape[-2:] != (3, 3):
        raise ValueError(f"keypoints must have shape (..., 3, 3), got {k.shape}")
    batch = k.shape[:-2]
    flat = k.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4, 4))
    canon = canonical_keypoints()
    for i, (c, l, r) in enumerate(flat):
        if robust:
            out[i] = kabsch(canon, np.stack([c, l, r]))
        else:
            tcp = 0.5 * (l + r)
            x = normalize(r - l)
            zr = tcp - c
            z = normalize(zr - np.dot(zr, x) * x)
            y = np.cross(z, x)
            out[i] = make_pose(np.stack([x, y, z], axis=1), tcp)
    return out.reshape(*batch, 4, 4)


def keypoints_orientation(k: np.ndarray) -> np.ndarray:
    """Stage II's orientation code [l − c, r − c] → (…, 6)."""
    k = np.asarray(k, dtype=float)
    return np.concatenate([k[..., 1, :] - k[..., 0, :], k[..., 2, :] - k[..., 0, :]], axis=-1)


def orientation_to_rotation(o: np.ndarray) -> np.ndarray:
    """Inverse of :func:`keypoints_orientation` (…, 6) → rotation (…, 3, 3), via Kabsch."""
    o = np.asarray(o, dtype=float)
    batch = o.shape[:-1]
    flat = o.reshape(-1, 6)
    canon = canonical_keypoints()
    canon_rel = canon - canon[0]
    out = np.empty((len(flat), 3, 3))
    for i, v in enumerate(flat):
        pts = np.stack([np.zeros(3), v[:3], v[3:]])
        # Kabsch on the triplet relative to c; its centroid shift is irrelevant to the rotation.
        out[i] = kabsch(canon_rel, pts)[:3, :3]
    return out.reshape(*batch, 3, 3)


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 10s³ − 15s⁴ + 6s⁵ of s ∈ [0, 1] (clipped): the timing of a human reach
    (Flash & Hogan) that both the demonstrations and the robot's approach moves follow."""
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def resample_poses(t_src: np.ndarray, poses: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Poses (N, 4, 4) stamped ``t_src`` (increasing) at the times ``t_dst``: linear position, SLERP
    rotation, held at the ends."""
    idx = np.clip(np.searchsorted(t_src, t_dst, side="right") - 1, 0, len(t_src) - 1)
    nxt = np.minimum(idx + 1, len(t_src) - 1)
    span = np.where(nxt > idx, t_src[nxt] - t_src[idx], 1.0)
    f = np.clip((t_dst - t_src[idx]) / span, 0, 1)
    R = np.stack([slerp(poses[i, :3, :3], poses[j, :3, :3], s) for i, j, s in zip(idx, nxt, f)])
    p = (1 - f)[:, None] * poses[idx, :3, 3] + f[:, None] * poses[nxt, :3, 3]
    return make_pose(R, p)

