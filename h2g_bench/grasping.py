"""Antipodal parallel-jaw grasp sampling on a mesh (the stand-in for GraspNet / AnyGrasp).

A candidate is a pair of surface points joined by a chord whose two surface normals both lie in
the friction cone of the closing axis (half-angle atan μ; μ = 0.15 → 8.5°, which is what the
simulator uses, so a sampled grasp is force-closure there), a width the gripper can span, and an
approach direction around the closing axis for which the open gripper (fingers and palm) does not
penetrate the object. The TCP sits at the chord's midpoint (DESIGN §3 axes: x = closing axis from
the left to the right finger, z = approach).

Used by the data generator (the UMI grasp a demonstrator chooses), by MimicFunc / 3DFlowAction /
Computed (their grasp proposals) and by tests (force closure on a box and a cylinder).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from h2g_bench.geometry import make_pose, normalize, transform_points
from h2g_bench.grippers import UMI, ParallelGripper
from h2g_bench.sdf import GridSDF


@dataclass
class Grasp:
    T_obj_tcp: np.ndarray  # TCP pose in the object frame
    width: float  # object width along the closing axis at the contacts
    contacts: np.ndarray  # (2, 3) left / right contact points, object frame
    normals: np.ndarray  # (2, 3) outward surface normals at the contacts
    quality: float  # 1 = perfectly antipodal, 0 = at the friction-cone edge

    @property
    def approach(self) -> np.ndarray:
        return self.T_obj_tcp[:3, 2]


def gripper_points(width: float, gripper: ParallelGripper = UMI, open_margin: float = 0.01,
                   n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the open gripper in its TCP frame: (finger points, palm points)."""
    half = width / 2 + open_margin + gripper.finger_thickness / 2
    zs = np.linspace(-(gripper.finger_length - gripper.tcp_depth), gripper.tcp_depth, 2 * n)
    ys = np.linspace(-gripper.finger_depth / 2, gripper.finger_depth / 2, 3)
    fingers = np.array([[sx * half, y, z] for sx in (-1, 1) for y in ys for z in zs])
    pz = -(gripper.finger_length - gripper.tcp_depth) - 0.01
    xs = np.linspace(-gripper.palm_half_width, gripper.palm_half_width, 2 * n)
    palm = np.array([[x, y, pz] for x in xs for y in np.linspace(-0.02, 0.02, 3)])
    return fingers, palm


def _frame(x: np.ndarray, z_hint: np.ndarray) -> np.ndarray:
    z = normalize(z_hint - np.dot(z_hint, x) * x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def sample_antipodal(mesh: trimesh.Trimesh, rng: np.random.Generator, *, n_points: int = 300,
                     n_approach: int = 12, mu: float = 0.15, gripper: ParallelGripper = UMI,
                     sdf: GridSDF | None = None, min_width: float = 0.008,
                     clearance: float = 0.001) -> list[Grasp]:
    """All collision-free antipodal grasps found from ``n_points`` random surface samples."""
    sdf = sdf or GridSDF(mesh)
    cone = np.arctan(mu)
    pts, face = trimesh.sample.sample_surface(mesh, n_points, seed=int(rng.integers(2**31)))
    normals = mesh.face_normals[face]
    origins = pts - 1e-4 * normals
    locs, ray_idx, tri = mesh.ray.intersects_location(origins, -normals, multiple_hits=False)
    out: list[Grasp] = []
    for loc, i, t in zip(locs, ray_idx, tri):
        p1, n1 = pts[i], normals[i]
        p2, n2 = loc, mesh.face_normals[t]
        chord = p2 - p1
        w = float(np.linalg.norm(chord))
        if not (min_width <= w <= gripper.max_width - 0.004):
            continue
        x = chord / w  # from the left contact (p1) to the right contact (p2)
        a1 = np.arccos(np.clip(np.dot(-n1, x), -1, 1))
        a2 = np.arccos(np.clip(np.dot(n2, x), -1, 1))
        if max(a1, a2) > cone:
            continue
        quality = 1.0 - max(a1, a2) / cone
        fingers, palm = gripper_points(w, gripper)
        centre = 0.5 * (p1 + p2)
        ref = normalize(np.cross(x, rng.normal(size=3)))
        for k in range(n_approach):
            ang = 2 * np.pi * k / n_approach
            z_hint = np.cos(ang) * ref + np.sin(ang) * np.cross(x, ref)
            R = _frame(x, z_hint)
            T = make_pose(R, centre)
            if np.min(sdf(transform_points(T, fingers))) < clearance:
                continue
            if np.min(sdf(transform_points(T, palm))) < 0.004:
                continue
            out.append(Grasp(T, w, np.stack([p1, p2]), np.stack([n1, n2]), quality))
    return out
