"""A parametric articulated human hand with the 21 MANO-order joints.

Skeleton: bone (joint-to-joint) lengths from Buryanov & Kotiuk 2010 (adult radiographs), scaled
isotropically to the demonstrator's hand length (ANSUR II adults; Snyder 1977 children — the
reference notes that proportions barely change with age). Joint limits are the AAOS norms
(MCP 0–90° flexion, PIP 0–100°, DIP 0–90°, ±20° abduction; thumb CMC/MCP/IP).

Frame (right hand): origin at the wrist; x distal (toward the middle finger), y radial (toward
the thumb), z dorsal — the palm faces −z. A left hand is the mirror image (y ↦ −y of every point),
built from the same parameters.

The surface is a set of points rigidly attached to the bones (capsules around the phalanges and
metacarpals, a box for the palm); a posed hand's points come from the same forward kinematics as
its joints, so points and joints always agree.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass

import numpy as np

from h2g_bench.geometry import rot_x, rot_y, rot_z

ADULT_REF_LENGTH = 0.193  # m, ANSUR II male mean hand length, the scale of the bone table below

# Per finger: MCP position in the hand frame (m, at the reference length) and phalanx lengths.
FINGERS = {
    "index": ((0.098, 0.026, 0.0), (0.0398, 0.0224, 0.0158)),
    "middle": ((0.104, 0.006, 0.0), (0.0446, 0.0263, 0.0174)),
    "ring": ((0.097, -0.014, 0.0), (0.0414, 0.0257, 0.0173)),
    "pinky": ((0.088, -0.032, 0.0), (0.0327, 0.0181, 0.0160)),
}
THUMB_CMC = (0.028, 0.022, -0.010)
THUMB_LENGTHS = (0.0462, 0.0316, 0.0217)
BONE_RADIUS = {"prox": 0.0095, "mid": 0.0085, "dist": 0.0075, "thumb": 0.0105}

# AAOS joint limits (radians): flexion ranges and abduction
MCP_FLEX = (np.radians(-20), np.radians(90))
PIP_FLEX = (0.0, np.radians(100))
DIP_FLEX = (0.0, np.radians(90))

_THUMB_BASE = rot_z(np.radians(50)) @ rot_x(np.radians(-70))

# MANO joint order used across the package (h2g_bench.data.schema.MANO_JOINT_NAMES)
_ORDER = ["wrist",
          "index1", "index2", "index3", "middle1", "middle2", "middle3",
          "pinky1", "pinky2", "pinky3", "ring1", "ring2", "ring3",
          "thumb1", "thumb2", "thumb3",
          "thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip"]
FINGER_ORDER = ("thumb", "index", "middle", "ring", "pinky")
# rows of HandModel.joints belonging to each finger: its three bone origins, then its tip
FINGER_JOINTS = {f: [_ORDER.index(f"{f}{i}") for i in (1, 2, 3)] + [_ORDER.index(f"{f}_tip")] for f in FINGER_ORDER}


@dataclass
class HandPose:
    """Articulation: per finger (flex MCP/CMC, flex PIP/MCP, flex DIP/IP, abduction)."""

    angles: dict[str, np.ndarray]

    @staticmethod
    def interpolate(a: HandPose, b: HandPose, s: float) -> HandPose:
        return HandPose({k: (1 - s) * a.angles[k] + s * b.angles[k] for k in a.angles})


# Grasp pre-shapes (open) and fully closed targets per finger: [flex1, flex2, flex3, abduction].
# Opposing fingers are those that press against the object opposite the thumb.
GRASP_TYPES = {
    "pinch": {"opposing": ("index",), "open": {"index": (0.35, 0.35, 0.15, 0.0), "thumb": (0.5, 0.2, 0.1, 0.0)},
              "idle_curl": 0.55},
    "tripod": {"opposing": ("index", "middle"), "open": {"index": (0.35, 0.35, 0.15, 0.05),
                                                        "middle": (0.35, 0.35, 0.15, -0.05),
                                                        "thumb": (0.5, 0.2, 0.1, 0.0)}, "idle_curl": 0.5},
    "lateral": {"opposing": ("index",), "open": {"index": (0.6, 0.9, 0.5, 0.0), "thumb": (0.1, 0.1, 0.1, 0.0)},
                "idle_curl": 0.7},
    "spherical": {"opposing": ("index", "middle", "ring", "pinky"),
                  "open": {"index": (0.2, 0.2, 0.1, 0.2), "middle": (0.2, 0.2, 0.1, 0.0),
                           "ring": (0.2, 0.2, 0.1, -0.15), "pinky": (0.2, 0.2, 0.1, -0.3),
                           "thumb": (0.6, 0.2, 0.1, 0.0)}, "idle_curl": 0.0},
    "power": {"opposing": ("index", "middle", "ring", "pinky"),
              "open": {"index": (0.25, 0.3, 0.1, 0.0), "middle": (0.25, 0.3, 0.1, 0.0),
                       "ring": (0.25, 0.3, 0.1, 0.0), "pinky": (0.25, 0.3, 0.1, 0.0),
                       "thumb": (0.7, 0.1, 0.1, 0.0)}, "idle_curl": 0.0},
}
CLOSED = {"index": (1.45, 1.6, 1.2, 0.0), "middle": (1.45, 1.6, 1.2, 0.0), "ring": (1.45, 1.6, 1.2, 0.0),
          "pinky": (1.45, 1.6, 1.2, 0.0), "thumb": (1.2, 0.9, 1.1, 0.0)}


def open_pose(grasp_type: str) -> HandPose:
    spec = GRASP_TYPES[grasp_type]
    angles = {}
    for f in FINGER_ORDER:
        if f in spec["open"]:
            angles[f] = np.array(spec["open"][f], float)
        else:  # fingers not used in the grasp rest partly curled, as people hold them
            c = spec["idle_curl"]
            angles[f] = (1 - c) * np.array([0.2, 0.2, 0.1, 0.0]) + c * np.array(CLOSED[f])
    return HandPose(angles)


def close_toward(pose: HandPose, finger: str, c: float) -> np.ndarray:
    """Angles of ``finger`` a fraction c ∈ [0, 1] of the way from ``pose`` to fully closed."""
    a = pose.angles[finger]
    b = np.array(CLOSED[finger], float)
    b[3] = a[3]
    return (1 - c) * a + c * b


FINGER_MEMO = 512  # one finger's point sets a HandModel keeps (~2 kB each)
HAND_MEMO = 64  # whole-hand point sets a HandModel keeps (~19 kB each)


def remember(memo: dict, key: Hashable, limit: int, compute) -> np.ndarray:
    """``memo[key]``, computed (read-only) and kept if missing; at most ``limit`` kept, the oldest dropped."""
    pts = memo.get(key)
    if pts is None:
        pts = compute()
        pts.flags.writeable = False
        if len(memo) >= limit:
            memo.pop(next(iter(memo)))
        memo[key] = pts
    return pts


class HandModel:
    """One demonstrator's hand: skeleton scaled to ``length`` and a fixed surface sampling."""

    def __init__(self, length: float, side: str = "right", n_points: int = 778, seed: int = 0):
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        self.length = float(length)
        self.scale = self.length / ADULT_REF_LENGTH
        self.side = side
        self.n_points = int(n_points)
        self._bases = {f: np.array(mcp) * self.scale for f, (mcp, _lengths) in FINGERS.items()}
        self._bases["thumb"] = np.array(THUMB_CMC) * self.scale
        for base in self._bases.values():
            base.flags.writeable = False
        self._build_surface(np.random.default_rng(seed))

    # ------------------------------------------------------------------------------ FK
    def _chains(self, pose: HandPose, only: str | None = None):
        """Per finger (or only one): ([(origin, R, length) per bone], tip), right-hand frame, metres."""
        s = self.scale
        out = {}
        for f, (_mcp, lengths) in FINGERS.items():
            if only is not None and f != only:
                continue
            fl, f2, f3, ab = (float(v) for v in pose.angles[f])
            fl = min(max(fl, MCP_FLEX[0]), MCP_FLEX[1])
            f2 = min(max(f2, PIP_FLEX[0]), PIP_FLEX[1])
            f3 = min(max(f3, DIP_FLEX[0]), DIP_FLEX[1])
            ab = min(max(ab, -0.35), 0.35)
            R = rot_z(ab) @ rot_y(fl)
            p = self._bases[f]  # np.array(mcp) * s, computed once (read-only: a bone origin is shared)
            bones = []
            for L, ang in zip(lengths, (0.0, f2, f3)):
                if ang:
                    R = R @ rot_y(ang)
                bones.append((p, R, L * s))
                p = p + R[:, 0] * (L * s)
            out[f] = (bones, p)
        if only is not None and only != "thumb":
            return out
        # thumb: rests pointing radially-distally, rotated toward the palm (opposition)
        t1, t2, t3, _ = (float(v) for v in pose.angles["thumb"])
        R = _THUMB_BASE @ rot_y(min(max(t1, -0.2), 1.3) * 0.9)
        p = self._bases["thumb"]
        bones = []
        for L, ang in zip(THUMB_LENGTHS, (0.0, min(max(t2, -0.2), 1.0), min(max(t3, -0.3), 1.4))):
            if ang:
                R = R @ rot_y(ang)
            bones.append((p, R, L * s))
            p = p + R[:, 0] * (L * s)
        out["thumb"] = (bones, p)
        return out

    def _mirror(self, p: np.ndarray) -> np.ndarray:
        if self.side == "left":
            p = p.copy()
            p[..., 1] *= -1
        return p

    def joints(self, pose: HandPose) -> np.ndarray:
        """(21, 3) joints in the hand frame, MANO order."""
        return self.joints_and_points(pose, points=False)[0]

    def points(self, pose: HandPose, finger: str | None = None) -> np.ndarray:
        """Surface points (n_points, 3) in the hand frame (or only those of one finger)."""
        # Both are asked for again and again by the hand placement: a whole hand (its grasp type's open
        # pre-shape on every placement, each placed hand again for its contact centre) and one finger
        # (every placement closes each through the same steps from the same pre-shape). Answers are kept,
        # read-only, keyed by the angles' bits; one finger's points depend on its own four angles only.
        if finger is None:
            key = b"".join(np.asarray(pose.angles[f], dtype=np.float64).tobytes() for f in FINGER_ORDER)
            return remember(self._hand_memo, key, HAND_MEMO, lambda: self.joints_and_points(pose)[1])
        key = np.asarray(pose.angles[finger], dtype=np.float64).tobytes()
        return remember(self._finger_memo.setdefault(finger, {}), key, FINGER_MEMO,
                         lambda: self._finger_points(self._chains(pose, only=finger)[finger][0], finger))

    def finger_fk(self, pose: HandPose, finger: str) -> tuple[np.ndarray, np.ndarray]:
        """One finger's joints (4, 3: the rows :data:`FINGER_JOINTS` of :meth:`joints`) and its surface
        points (those of :meth:`finger_mask`), from that finger's chain alone (the hand fit's hot path)."""
        bones, tip = self._chains(pose, only=finger)[finger]
        J = self._mirror(np.stack([o for o, _R, _L in bones] + [tip]))
        return J, self._finger_points(bones, finger)

    def _finger_points(self, bones, finger: str) -> np.ndarray:
        """The points of :meth:`finger_mask` in its order, each bone's rows placed by the same product
        as the whole hand's (so the same bits), written straight into the finger's rows: the hand
        placement asks ~100,000 times per generated object, and a full-hand buffer and its mask cost
        half of each call."""
        layout = self._finger_layouts.get(finger)
        if layout is None:
            fi = FINGER_ORDER.index(finger)
            rows = np.flatnonzero(self._finger_of == fi)
            layout = (len(rows), [(b, np.searchsorted(rows, idx), self._local[idx])
                                  for (g, b), idx in self._groups.items() if g == fi])
            self._finger_layouts[finger] = layout
        n, parts = layout
        out = np.empty((n, 3))
        for b, at, local in parts:
            o, R, _L = bones[b]
            out[at] = local @ R.T + o
        return self._mirror(out)

    def joints_and_points(self, pose: HandPose, finger: str | None = None, points: bool = True):
        """Both from one forward-kinematics pass (the optimiser's hot path)."""
        ch = self._chains(pose)
        named = {"wrist": np.zeros(3)}
        for f in ("index", "middle", "ring", "pinky", "thumb"):
            bones, tip = ch[f]
            for i, (o, _R, _L) in enumerate(bones):
                named[f"{f}{i + 1}"] = o
            named[f"{f}_tip"] = tip
        J = self._mirror(np.stack([named[n] for n in _ORDER]))
        if not points:
            return J, None
        if finger is None:
            out = np.empty((self.n_points, 3))
            out[self._palm_idx] = self._local[self._palm_idx]
            groups = self._groups
        else:
            fi = FINGER_ORDER.index(finger)
            groups = {k: v for k, v in self._groups.items() if k[0] == fi}
            out = np.empty((self.n_points, 3))
        for (fi, b), idx in groups.items():
            o, R, _L = ch[FINGER_ORDER[fi]][0][b]
            out[idx] = self._local[idx] @ R.T + o
        if finger is not None:
            out = out[self._finger_of == FINGER_ORDER.index(finger)]
        return J, self._mirror(out)

    def finger_mask(self, finger: str) -> np.ndarray:
        return self._finger_of == FINGER_ORDER.index(finger)

    # ------------------------------------------------------------------------------ surface
    def _build_surface(self, rng: np.random.Generator) -> None:
        s = self.scale
        ref = self._chains(open_pose("spherical"))
        items = []  # (finger idx, bone idx, length, radius)
        for f_idx, f in enumerate(FINGER_ORDER):
            bones, _ = ref[f]
            for b, (_o, _R, L) in enumerate(bones):
                r = BONE_RADIUS["thumb" if f == "thumb" else ("prox", "mid", "dist")[b]] * s
                items.append((f_idx, b, L, r))
        palm_dims = np.array([0.095, 0.075, 0.026]) * s
        palm_area = 2 * (palm_dims[0] * palm_dims[1] + palm_dims[0] * palm_dims[2] + palm_dims[1] * palm_dims[2])
        areas = np.array([2 * np.pi * r * L + 2 * np.pi * r * r for _, _, L, r in items] + [palm_area])
        counts = np.floor(areas / areas.sum() * self.n_points).astype(int)
        counts[-1] += self.n_points - counts.sum()
        local, finger_of, bone_of = [], [], []
        for (f_idx, b, L, r), n in zip(items, counts[:-1]):
            t = rng.uniform(-0.15 * r / L, 1.0 + 0.6 * r / L, n) * L  # past the tip: the finger pad
            phi = rng.uniform(0, 2 * np.pi, n)
            rr = np.where((t > L) | (t < 0), r * np.sqrt(np.clip(1 - (np.maximum(t - L, -t) / r) ** 2, 0.05, 1)), r)
            local.append(np.stack([t, rr * np.cos(phi), rr * np.sin(phi)], 1))
            finger_of += [f_idx] * n
            bone_of += [b] * n
        n = counts[-1]
        u = rng.uniform(-0.5, 0.5, (n, 3)) * palm_dims
        face = rng.integers(0, 3, n)
        u[np.arange(n), face] = np.sign(rng.uniform(-1, 1, n)) * palm_dims[face] / 2
        u[:, 0] += palm_dims[0] / 2 + 0.008 * s
        u[:, 1] -= 0.0 * s
        local.append(u)
        finger_of += [-1] * n
        bone_of += [-1] * n
        self._local = np.concatenate(local)
        self._finger_of = np.array(finger_of)
        self._bone_of = np.array(bone_of)
        self._palm_idx = np.flatnonzero(self._finger_of == -1)
        self._groups = {(fi, b): np.flatnonzero((self._finger_of == fi) & (self._bone_of == b))
                        for fi in range(len(FINGER_ORDER)) for b in range(3)}
        self._finger_layouts: dict[str, tuple[int, list]] = {}  # _finger_points' rows, per finger, on first use
        self._finger_memo: dict[str, dict[bytes, np.ndarray]] = {}  # points(pose, finger)'s recent answers
        self._hand_memo: dict[bytes, np.ndarray] = {}  # points(pose)'s recent answers
        # one finger's points along a closing path, stacked (hand_first.close_finger), by (finger, first step)
        self.closing_memo: dict[tuple[str, bytes], np.ndarray] = {}

