"""Action codes for the learned methods and their recovery to SE(3) (leaderboard Table 5).

- ``keypoints`` (the paper's choice): the three keypoints [c, l, r] (9 numbers); the pose is the
  Kabsch fit of the canonical triplet, so noisy outputs still give a proper rotation.
- ``matrix``: the flattened rotation matrix and the translation (12); recovered by SVD projection.
- ``quat``: a unit quaternion (w, x, y, z) and the translation (7); recovered by normalisation.

Stage II's *orientation-only* codes drop the position: ``[l − c, r − c]`` (6), the 9 matrix
entries, or the quaternion (4). Positions in codes are in the caller's normalised frame (metres ×
``scale`` around an origin); orientations are scaled the same way only for keypoints, whose
orientation part is itself a length.
"""

from __future__ import annotations

import numpy as np

from h2g_bench.geometry import (
    keypoints_orientation,
    keypoints_to_tcp,
    matrix_to_quat,
    orientation_to_rotation,
    project_to_so3,
    quat_to_matrix,
    tcp_to_keypoints,
)

REPRESENTATIONS = ("keypoints", "matrix", "quat")
POSE_DIM = {"keypoints": 9, "matrix": 12, "quat": 7}
ORIENTATION_DIM = {"keypoints": 6, "matrix": 9, "quat": 4}


def _check(rep: str) -> None:
    if rep not in REPRESENTATIONS:
        raise ValueError(f"unknown action representation '{rep}' (choose from {REPRESENTATIONS})")


def _quat_canonical(q: np.ndarray) -> np.ndarray:
    """q and −q are the same rotation; keep w ≥ 0 so the regression target is single-valued."""
    return np.where(q[..., :1] < 0, -q, q)


def encode_pose(T: np.ndarray, rep: str, origin: np.ndarray, scale: float) -> np.ndarray:
    """TCP pose(s) (…, 4, 4) in world → code (…, POSE_DIM[rep])."""
    _check(rep)
    T = np.asarray(T, dtype=float)
    if rep == "keypoints":
        k = (tcp_to_keypoints(T) - origin) * scale
        return k.reshape(*T.shape[:-2], 9)
    t = (T[..., :3, 3] - origin) * scale
    if rep == "matrix":
        return np.concatenate([T[..., :3, :3].reshape(*T.shape[:-2], 9), t], axis=-1)
    return np.concatenate([_quat_canonical(matrix_to_quat(T[..., :3, :3])), t], axis=-1)


def decode_pose(code: np.ndarray, rep: str, origin: np.ndarray, scale: float) -> np.ndarray:
    """Code (…, POSE_DIM[rep]) → TCP pose(s) (…, 4, 4) with det(R) = 1."""
    _check(rep)
    code = np.asarray(code, dtype=float)
    if rep == "keypoints":
        return keypoints_to_tcp(code.reshape(*code.shape[:-1], 3, 3) / scale + origin)
    t = code[..., -3:] / scale + origin
    T = make_pose_batch(decode_orientation(code[..., :-3], rep, scale))
    T[..., :3, 3] = t
    return T


def encode_orientation(R: np.ndarray, rep: str, scale: float) -> np.ndarray:
    """Rotation(s) (…, 3, 3) → orientation code (…, ORIENTATION_DIM[rep])."""
    _check(rep)
    R = np.asarray(R, dtype=float)
    if rep == "keypoints":
        return keypoints_orientation(tcp_to_keypoints(make_pose_batch(R))) * scale
    if rep == "matrix":
        return R.reshape(*R.shape[:-2], 9)
    return _quat_canonical(matrix_to_quat(R))


def decode_orientation(code: np.ndarray, rep: str, scale: float) -> np.ndarray:
    """Orientation code (…, d) → rotation(s) (…, 3, 3), proper (det = 1)."""
    _check(rep)
    code = np.asarray(code, dtype=float)
    if rep == "keypoints":
        return orientation_to_rotation(code / scale)
    if rep == "matrix":
        return project_to_so3(code.reshape(*code.shape[:-1], 3, 3))
    q = code / np.maximum(np.linalg.norm(code, axis=-1, keepdims=True), 1e-9)
    return quat_to_matrix(q)


def make_pose_batch(R: np.ndarray) -> np.ndarray:
    T = np.zeros((*R.shape[:-2], 4, 4))
    T[..., :3, :3] = R
    T[..., 3, 3] = 1.0
    return T
