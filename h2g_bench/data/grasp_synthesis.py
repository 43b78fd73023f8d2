"""Placing a human hand on an object for a given gripper grasp, and choosing the grasp type.

The demonstrator's hand and the paired UMI grasp share the contact region (the paper's protocol:
the UMI operator imitates the hand's contact area and grasp orientation). Hand placement:

1. Pre-shape the hand for the grasp type (pinch, tripod, lateral, spherical, power).
2. Orient it so that the thumb → opposing-fingers axis matches the grasp's closing axis and the
   palm faces along the approach direction; put the pre-shape's grip centre on the grasp centre.
3. Back the hand off along the approach until the open hand does not penetrate the object (SDF).
4. Close every finger until it touches the surface (first SDF contact), like a real closing grasp.

A placement is kept only when the thumb and at least one opposing finger touch the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from h2g_bench.data.hand import FINGER_ORDER, GRASP_TYPES, HandModel, HandPose, close_toward, open_pose
from h2g_bench.geometry import make_pose, normalize, transform_points
from h2g_bench.grasping import Grasp
from h2g_bench.sdf import GridSDF

CONTACT_TOL = 0.0015  # m: a finger point this close to the surface counts as touching
MAX_PENETRATION = 0.006  # m: finger-pad soft tissue compresses a few mm under grip force


@dataclass
class HandGrasp:
    grasp_type: str
    T_obj_hand: np.ndarray  # wrist frame in the object frame
    pose: HandPose  # closed articulation
    touching: tuple[str, ...]


def choose_grasp_type(width: float, mass: float, rng: np.random.Generator) -> str:
    """A grasp-type mixture by object size (Feix et al.: ~60 % precision grasps for small objects)."""
    if width < 0.025:
        p = {"pinch": 0.40, "tripod": 0.25, "lateral": 0.20, "power": 0.10, "spherical": 0.05}
    elif width < 0.05:
        p = {"pinch": 0.20, "tripod": 0.30, "lateral": 0.05, "power": 0.25, "spherical": 0.20}
    else:
        p = {"pinch": 0.05, "tripod": 0.15, "lateral": 0.0, "power": 0.40, "spherical": 0.40}
    if mass > 0.2:  # heavy: shift toward power grasps
        p["power"] += 0.15
    names = list(p)
    w = np.array([p[n] for n in names])
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def _opposition(hand: HandModel, pose: HandPose, grasp_type: str) -> tuple[np.ndarray, np.ndarray]:
    """(grip centre, unit thumb→fingers axis) of a pre-shape, in the hand frame."""
    J = hand.joints(pose)
    names = {"thumb": 16, "index": 17, "middle": 18, "ring": 19, "pinky": 20}
    mid = {"index": 2, "middle": 5, "ring": 11, "pinky": 8}  # PIP joints (power wraps the mid phalanges)
    opp = GRASP_TYPES[grasp_type]["opposing"]
    if grasp_type == "power":
        target = np.mean([J[mid[f]] for f in opp], axis=0)
    elif grasp_type == "lateral":
        target = J[3]  # the side of the index middle phalanx
    else:
        target = np.mean([J[names[f]] for f in opp], axis=0)
    thumb = J[names["thumb"]]
    return 0.5 * (thumb + target), normalize(target - thumb)


def _rodrigues(v: np.ndarray) -> np.ndarray:
    """Single-vector Rodrigues (the optimiser's hot path; the batched version has more overhead)."""
    th = float(np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
    if th < 1e-12:
        return np.eye(3)
    k = v / th
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(th) * K + (1.0 - np.cos(th)) * (K @ K)


def _fingers_pose(pose0: HandPose, curls: dict[str, float]) -> HandPose:
    return HandPose({f: (close_toward(pose0, f, curls[f]) if f in curls else pose0.angles[f]) for f in FINGER_ORDER})


_TIP = {"thumb": 16, "index": 17, "middle": 18, "ring": 19, "pinky": 20}
_PIP = {"index": 2, "middle": 5, "ring": 11, "pinky": 8}


def _opposing_target(J: np.ndarray, grasp_type: str) -> np.ndarray:
    opp = GRASP_TYPES[grasp_type]["opposing"]
    if grasp_type == "power":
        return np.mean([J[_PIP[f]] for f in opp], axis=0)
    if grasp_type == "lateral":
        return J[3]
    return np.mean([J[_TIP[f]] for f in opp], axis=0)


def _centre_contact(hand: HandModel, pose: HandPose, T: np.ndarray, grasp: Grasp, sdf: GridSDF,
                    object_points: np.ndarray, opp: tuple[str, ...], iters: int = 3) -> tuple[np.ndarray, HandPose]:
    """Slide the hand along the surface (grasp y–z plane) so its contact centre meets the grasp centre.

    Demonstrators aim the grasp at a region; the contact patch of a finger lies behind its tip, so
    without this the patch centroid sits ~1 cm off the intended centre.
    """
    from h2g_bench.data.observe import hand_contact_centre

    y, z = grasp.T_obj_tcp[:3, 1], grasp.T_obj_tcp[:3, 2]
    centre = grasp.T_obj_tcp[:3, 3]
    for _ in range(iters):
        P = transform_points(T, hand.points(pose))
        c = hand_contact_centre(P, object_points)
        if c is None:
            break
        d = c - centre
        shift = -(np.dot(d, y) * y + np.dot(d, z) * z)
        if np.linalg.norm(shift) < 0.001:
            break
        T2 = T.copy()
        T2[:3, 3] += shift
        dd = sdf(transform_points(T2, hand.points(pose)))
        touching = [f for f in FINGER_ORDER if np.min(dd[hand.finger_mask(f)]) < 0.004]
        if np.min(dd) < -MAX_PENETRATION or "thumb" not in touching or not any(f in touching for f in opp):
            break
        T = T2
    return T, pose


def place_hand(hand: HandModel, grasp: Grasp, grasp_type: str, sdf: GridSDF, rng: np.random.Generator,
               twist_deg: float = 15.0, object_points: np.ndarray | None = None) -> HandGrasp | None:
    """Optimise wrist pose and finger closure so thumb and opposing fingers sit on the grasp contacts.

    Least squares over (wrist rotation increment, wrist translation, closure of the thumb and of each
    opposing finger) with residuals: thumb pad → left contact, opposing pads → right contact, SDF
    penetration of every hand point, and a pull toward the initial alignment (palm toward the approach).
    Idle fingers then close until they touch the surface or reach their resting curl.
    """
    from scipy.optimize import least_squares

    from h2g_bench.geometry import axis_angle_to_matrix

    pose0 = open_pose(grasp_type)
    centre_h, axis_h = _opposition(hand, pose0, grasp_type)
    palm_normal_h = np.array([0.0, 0.0, -1.0])  # palm faces −z (a y-mirror keeps it)
    b_h = normalize(palm_normal_h - np.dot(palm_normal_h, axis_h) * axis_h)
    Bh = np.stack([axis_h, b_h, np.cross(axis_h, b_h)], axis=1)
    x_g = grasp.T_obj_tcp[:3, 0]
    z_g = grasp.T_obj_tcp[:3, 2]
    Bo = np.stack([x_g, z_g, np.cross(x_g, z_g)], axis=1)  # thumb at the left contact: axis → +x
    tw = np.radians(rng.uniform(-twist_deg, twist_deg))
    R0 = axis_angle_to_matrix(x_g * tw) @ Bo @ Bh.T
    t0 = grasp.T_obj_tcp[:3, 3] - R0 @ centre_h
    opp = GRASP_TYPES[grasp_type]["opposing"]
    active = ("thumb", *opp)
    r_pad = 0.008 * hand.scale
    tgt_thumb = grasp.contacts[0] + grasp.normals[0] * r_pad
    tgt_opp = grasp.contacts[1] + grasp.normals[1] * r_pad

    def unpack(x):
        R = axis_angle_to_matrix(x[:3]) @ R0
        t = t0 + x[3:6]
        curls = dict(zip(active, x[6:]))
        return R, t, _fingers_pose(pose0, curls)

    # every point of the active fingers (they wrap the object), a subsample of the rest
    act_mask = np.zeros(hand.n_points, dtype=bool)
    for f in active:
        act_mask |= hand.finger_mask(f)
    rest = np.flatnonzero(~act_mask)
    sub = np.concatenate([np.flatnonzero(act_mask),
                          np.random.default_rng(0).choice(rest, min(80, len(rest)), replace=False)])

    cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def fk(x):  # finite differences perturb one parameter at a time: reuse FK for pose-only steps
        key = tuple(np.round(x[6:], 12))
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            J, P = hand.joints_and_points(_fingers_pose(pose0, dict(zip(active, x[6:]))))
            cache[key] = (J, P[sub])
        return cache[key]

    def residuals(x):
        R = _rodrigues(x[:3]) @ R0
        t = t0 + x[3:6]
        Jl, Pl = fk(x)
        J = Jl @ R.T + t
        P = Pl @ R.T + t
        pen = np.maximum(0.0, 0.0005 - sdf(P))
        return np.concatenate([
            10.0 * (J[_TIP["thumb"]] - tgt_thumb),
            10.0 * (_opposing_target(J, grasp_type) - tgt_opp),
            100.0 * pen,
            0.02 * x[:3],
        ])

    x0 = np.concatenate([np.zeros(6), np.full(len(active), 0.3)])
    lb = np.concatenate([np.full(3, -0.6), np.full(3, -0.08), np.full(len(active), -0.6)])  # < 0: wider than the pre-shape
    ub = np.concatenate([np.full(3, 0.6), np.full(3, 0.08), np.ones(len(active))])
    sol = least_squares(residuals, x0, bounds=(lb, ub), max_nfev=25, x_scale="jac", diff_step=1e-3)
    R, t, pose = unpack(sol.x)
    T = make_pose(R, t)
    # squeeze: active fingers that stopped short keep closing until they touch; idle fingers close
    # until contact or their resting curl
    angles = dict(pose.angles)
    for f in FINGER_ORDER:
        best = angles[f]
        if f in active:
            if np.min(sdf(transform_points(T, hand.points(pose, finger=f)))) < CONTACT_TOL + 0.002:
                continue
            for c in np.linspace(0.0, 0.6, 13)[1:]:
                trial = HandPose({**angles, f: close_toward(HandPose(angles), f, c)})
                if np.min(sdf(transform_points(T, hand.points(trial, finger=f)))) < CONTACT_TOL:
                    best = trial.angles[f]
                    break
            angles[f] = best
            continue
        for c in np.linspace(0.0, 1.0, 11)[1:]:
            trial = HandPose({**angles, f: close_toward(HandPose(angles), f, c)})
            if np.min(sdf(transform_points(T, hand.points(trial, finger=f)))) < CONTACT_TOL:
                break
            best = trial.angles[f]
        angles[f] = best
    final = HandPose(angles)
    P = transform_points(T, hand.points(final))
    d = sdf(P)
    if np.min(d) < -MAX_PENETRATION:  # deeper than soft tissue compresses: reject
        return None
    touching = tuple(f for f in FINGER_ORDER if np.min(d[hand.finger_mask(f)]) < 0.004)
    if "thumb" not in touching or not any(f in touching for f in opp):
        return None
    if object_points is not None:  # centre the demonstrated contact region on the grasp
        T, final = _centre_contact(hand, final, T, grasp, sdf, object_points, opp)
        R, t = T[:3, :3], T[:3, 3]
    J = hand.joints(final) @ R.T + t
    if max(np.linalg.norm(J[_TIP["thumb"]] - tgt_thumb), np.linalg.norm(_opposing_target(J, grasp_type) - tgt_opp)) > 0.025:
        return None
    return HandGrasp(grasp_type, T, final, touching)
