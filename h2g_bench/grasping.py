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

from h2g_bench.geometry import cross3, make_pose, normalize, transform_points
from h2g_bench.grippers import G1, UMI, ParallelGripper
from h2g_bench.raycast import intersects_location
from h2g_bench.sdf import GridSDF
from h2g_bench.sim.scene_constants import TABLE_TOP_Z

TABLE_CLEARANCE = 0.002  # m between the lowest finger point and the table top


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


def sample_antipodal(mesh: trimesh.Trimesh, rng: np.random.Generator, *, n_points: int = 300,
                     n_approach: int = 12, mu: float = 0.15, gripper: ParallelGripper = UMI,
                     sdf: GridSDF | None = None, min_width: float = 0.008,
                     clearance: float = 0.001) -> list[Grasp]:
    """All collision-free antipodal grasps found from ``n_points`` random surface samples."""
    sdf = sdf or GridSDF(mesh)
    cone = np.arctan(mu)
    # each approach's cos and sin, each computed alone as a loop over the approaches would
    cs = np.array([(np.cos(2 * np.pi * k / n_approach), np.sin(2 * np.pi * k / n_approach)) for k in range(n_approach)])
    pts, face = trimesh.sample.sample_surface(mesh, n_points, seed=int(rng.integers(2**31)))
    normals = mesh.face_normals[face]
    origins = pts - 1e-4 * normals
    locs, ray_idx, tri = intersects_location(mesh, origins, -normals, multiple_hits=False)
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
        ref = normalize(cross3(x, rng.normal(size=3)))
        T = make_pose(_frames(x, cs[:, :1] * ref + cs[:, 1:] * cross3(x, ref)), centre)
        ok = _clear(sdf, T, fingers, np.arange(n_approach), clearance)
        for k in _clear(sdf, T, palm, ok, 0.004):
            out.append(Grasp(T[k].copy(), w, np.stack([p1, p2]), np.stack([n1, n2]), quality))
    return out


def _frames(x: np.ndarray, z_hints: np.ndarray) -> np.ndarray:
    """The gripper frames (n, 3, 3) with closing axis ``x`` and approach along each row of ``z_hints`` (n, 3),
    made orthogonal to ``x``: z = normalize(z_hint − (z_hint·x) x), y = z × x. Written element by element,
    it has the same bits as one frame at a time with ``np.dot`` and :func:`cross3` (a 3-vector's ``np.dot``
    sums its products in order, as here; ``tests/test_generator_fast_paths.py`` compares them)."""
    d = (z_hints[:, 0] * x[0] + z_hints[:, 1] * x[1]) + z_hints[:, 2] * x[2]
    z = normalize(z_hints - d[:, None] * x)
    y = np.stack([z[:, 1] * x[2] - z[:, 2] * x[1], z[:, 2] * x[0] - z[:, 0] * x[2], z[:, 0] * x[1] - z[:, 1] * x[0]],
                 axis=1)
    return np.stack([np.broadcast_to(x, z.shape), y, z], axis=2)


def _clear(sdf: GridSDF, T: np.ndarray, points: np.ndarray, which: np.ndarray, gap: float) -> np.ndarray:
    """The indices of ``which`` at whose pose ``T[k]`` every one of ``points`` (gripper frame) lies at least
    ``gap`` from the object. Each pose's points are placed by :func:`transform_points`'s own product (the
    same bits as one pose at a time) and queried together: a field's values are per point."""
    if not len(which):
        return which
    placed = np.concatenate([transform_points(T[k], points) for k in which])
    return which[sdf(placed).reshape(len(which), -1).min(axis=1) >= gap]


# ----------------------------------------------------------------------------- table clearance
def _gripper_outline(gripper) -> tuple[np.ndarray, np.ndarray]:
    """Corner points of the open fingers and palm in the TCP frame, as base + |x|-scaling by width.

    A point is ``base + sx * (w / 2) * e_x`` where ``sx`` is its side (±1, 0 for the palm).
    """
    m, th, L, d = 0.01, gripper.finger_thickness, gripper.finger_length, gripper.finger_depth
    zs = (-(L - gripper.tcp_depth), gripper.tcp_depth)
    base, side = [], []
    for sx in (-1.0, 1.0):
        for x_off in (0.0, th):
            for y in (-d / 2, d / 2):
                for z in zs:
                    base.append([sx * (m + x_off), y, z])
                    side.append(sx)
    pz = -(L - gripper.tcp_depth) - 0.01
    for x in (-gripper.palm_half_width, gripper.palm_half_width):
        for y in (-0.02, 0.02):
            base.append([x, y, pz])
            side.append(0.0)
    return np.array(base), np.array(side)


_OUTLINES = [_gripper_outline(g) for g in (UMI, G1)]


def _lowest_z(W: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Lowest world z of either gripper's outline for TCP poses W (G, 4, 4) and widths (G,)."""
    W = np.asarray(W).reshape(-1, 4, 4)
    width = np.asarray(width, float).reshape(-1)
    low = np.full(len(W), np.inf)
    for base, side in _OUTLINES:
        pts = base[None] + (side[None, :, None] * (width[:, None, None] / 2)) * np.array([1.0, 0, 0])
        z = np.einsum("gj,gpj->gp", W[:, 2, :3], pts) + W[:, 2, 3][:, None]
        low = np.minimum(low, z.min(axis=1))
    return low


def clears_table(T_world_tcp: np.ndarray, width: float) -> bool:
    """Both grippers' fingers and palms stay above the table top (the G1 executes the UMI's TCP)."""
    return bool(_lowest_z(T_world_tcp, np.array([width]))[0] > TABLE_TOP_Z + TABLE_CLEARANCE)


def approach_ok(T_world_tcp: np.ndarray) -> bool:
    """Approach from above or the side (a person does not grasp from under the table)."""
    return bool(T_world_tcp[2, 2] < 0.25)


def table_feasible_mask(O: np.ndarray, grasps: list[Grasp], max_shift: float = 0.03) -> np.ndarray:
    """Which of ``grasps`` :func:`table_feasible_grasps` keeps at O, in one vectorised pass: every
    grasp's verdict is computed exactly as alone (test: batched = one by one)."""
    if not grasps:
        return np.zeros(0, dtype=bool)
    return _table_feasibility(O, grasps, max_shift)[0]


def _table_feasibility(O: np.ndarray, grasps: list[Grasp], max_shift: float) -> tuple[np.ndarray, np.ndarray]:
    """(usable, back-off along −z_tcp) per grasp at object pose O."""
    T = np.stack([g.T_obj_tcp for g in grasps])
    W = O[None] @ T
    w = np.array([g.width for g in grasps])
    zc = W[:, 2, 2]
    low = _lowest_z(W, w)
    need = TABLE_TOP_Z + TABLE_CLEARANCE + 1e-4 - low
    # backing off by s along −z_tcp raises every point by −s·zc (zc < 0 when approaching downward)
    shift = np.where(need <= 0, 0.0, np.where(zc < -1e-3, need / np.maximum(-zc, 1e-3), np.inf))
    return (zc < 0.25) & (shift <= max_shift), shift


def table_feasible_grasps(O: np.ndarray, grasps: list[Grasp], max_shift: float = 0.03) -> list[Grasp]:
    """The grasps usable at object pose O: approach from above or the side, table cleared.

    A grasp whose fingertips would touch the table is backed off along its approach axis (up to
    ``max_shift``), so the contacts sit deeper on the pads, as when a person grasps a low object
    with the fingertips just above the table.
    """
    if not grasps:
        return []
    ok, shift = _table_feasibility(O, grasps, max_shift)
    out = []
    for i in np.flatnonzero(ok):
        g = grasps[i]
        if shift[i] > 0:
            g = Grasp(g.T_obj_tcp @ make_pose(None, [0.0, 0.0, -float(shift[i])]), g.width, g.contacts,
                      g.normals, g.quality)
        out.append(g)
    return out


def snap_grasp_to_contact(mesh: trimesh.Trimesh, sdf: GridSDF, grasp: Grasp, target: np.ndarray,
                          mu: float = 0.15) -> Grasp:
    """``grasp`` moved (within its y–z plane, at most 15 mm) toward ``target`` (the demonstrator's
    contact centre, object frame), onto the object's surface along its closing axis, where the two
    points are still an antipodal pair inside the UMI's opening and the fingers and palm stay clear;
    ``grasp`` itself where no such move exists. How the UMI operator imitates where the hand held."""
    T = grasp.T_obj_tcp
    x, y, z = T[:3, 0], T[:3, 1], T[:3, 2]
    d = target - T[:3, 3]
    shift = np.dot(d, y) * y + np.dot(d, z) * z
    if np.linalg.norm(shift) > 0.015:
        shift *= 0.015 / np.linalg.norm(shift)
    for frac in (1.0, 0.6, 0.3):
        c = T[:3, 3] + frac * shift
        locs, _, tri = intersects_location(mesh, np.stack([c, c]), np.stack([-x, x]), multiple_hits=True)
        if len(locs) < 2:
            continue
        s = (locs - c) @ x
        left = np.flatnonzero(s < 0)
        right = np.flatnonzero(s > 0)
        if not len(left) or not len(right):
            continue
        li = left[np.argmin(-s[left])]
        ri = right[np.argmin(s[right])]
        p1, p2 = locs[li], locs[ri]
        n1, n2 = mesh.face_normals[tri[li]], mesh.face_normals[tri[ri]]
        w = float(np.linalg.norm(p2 - p1))
        if w > UMI.max_width - 0.004 or w < 0.008:
            continue
        cone = np.arctan(mu)
        if np.arccos(np.clip(np.dot(-n1, x), -1, 1)) > cone or np.arccos(np.clip(np.dot(n2, x), -1, 1)) > cone:
            continue
        Tn = T.copy()
        Tn[:3, 3] = 0.5 * (p1 + p2)
        f2, p2s = gripper_points(w)
        if np.min(sdf(transform_points(Tn, f2))) < 0.001 or np.min(sdf(transform_points(Tn, p2s))) < 0.004:
            continue
        return Grasp(Tn, w, np.stack([p1, p2]), np.stack([n1, n2]), grasp.quality)
    return grasp
