"""Named cameras: one definition used by the renderer and by the data generator's projections.

The four demonstration viewpoints of the paper's Table 8 plus the fixed overhead camera 0.4 m above
the table (the real-robot setup). Poses are given by eye / target points, so the MuJoCo camera
(looks along −z, y up) and the OpenCV pinhole model (looks along +z, y down) derive from the same
numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from h2g_bench.geometry import make_pose, normalize
from h2g_bench.sim.scene_constants import TABLE_CENTER, TABLE_TOP_Z


@dataclass(frozen=True)
class CameraSpec:
    name: str
    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy_deg: float
    width: int = 640
    height: int = 480

    def _axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        eye, target = np.array(self.eye), np.array(self.target)
        f = normalize(target - eye)
        up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
        x = normalize(np.cross(f, up))
        y = np.cross(x, f)
        return x, y, f  # right, up, forward

    def mujoco_xyaxes(self) -> list[float]:
        x, y, _ = self._axes()
        return [*x.tolist(), *y.tolist()]

    def T_world_cam(self) -> np.ndarray:
        """OpenCV camera pose in the world: x right, y down, z forward."""
        x, y, f = self._axes()
        return make_pose(np.stack([x, -y, f], axis=1), np.array(self.eye))

    def K(self) -> np.ndarray:
        fy = 0.5 * self.height / np.tan(np.radians(self.fovy_deg) / 2)
        return np.array([[fy, 0, self.width / 2], [0, fy, self.height / 2], [0, 0, 1.0]])


_TC = (TABLE_CENTER[0], TABLE_CENTER[1], TABLE_TOP_Z)

CAMERAS: dict[str, CameraSpec] = {
    # R1 Lite head camera (reference §1.4: (0.154, 0.03, 1.276) in the init pose), looking at the table.
    "first_person": CameraSpec("first_person", (0.154, 0.03, 1.276), (0.50, 0.0, TABLE_TOP_Z), 73.5),
    "ego_topdown": CameraSpec("ego_topdown", (0.22, 0.0, 1.45), (0.48, 0.0, TABLE_TOP_Z), 60.0),
    "third_person": CameraSpec("third_person", (1.30, 0.55, 1.20), (0.45, 0.0, TABLE_TOP_Z + 0.05), 50.0),
    "exo_topdown": CameraSpec("exo_topdown", (0.62, 0.0, 1.65), (0.50, 0.0, TABLE_TOP_Z), 55.0),
    # The fixed real-robot camera, 0.4 m above the table, facing down.
    "overhead": CameraSpec("overhead", (_TC[0] - 0.05, _TC[1], TABLE_TOP_Z + 0.40), _TC, 90.0),
}


def project(points_world: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole projection → (pixels (…, 2), depth (…)); depth ≤ 0 means behind the camera."""
    p = np.asarray(points_world, dtype=float)
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    pc = (p - t) @ R
    z = pc[..., 2]
    zs = np.where(np.abs(z) < 1e-9, 1e-9, z)
    uv = (pc[..., :2] / zs[..., None]) @ K[:2, :2].T + K[:2, 2]
    return uv, z


def unproject(uv: np.ndarray, depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Inverse of :func:`project` for pixels with known depth (e.g. from an RGB-D frame)."""
    uv = np.asarray(uv, dtype=float)
    d = np.asarray(depth, dtype=float)
    xy = (uv - K[:2, 2]) / np.array([K[0, 0], K[1, 1]])
    pc = np.concatenate([xy * d[..., None], d[..., None]], axis=-1)
    return pc @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
