"""Hand-first grasp synthesis for flips: place the hand, then derive the UMI grasp from its contacts.

Fitting a hand onto a pre-chosen antipodal grasp (:func:`~h2g_bench.synth.grasp_synthesis.fit_hand`)
rarely survives a flip: the grasp must be usable at two resting faces, and of those few the hand
reaches the contacts or centres on the jaws seldom (``benchmarks/generation_funnel.py`` on draft
revision 4's test objects: 4 % of the hand placements a flip tried were paired; no flip planned in
72 tasks). People flip an object by holding it from the side, across the axis it tips about, so the
hand keeps the same hold through the turn. This module does that:

1. **Close along the axis the object tips about** between its start face and the target face
   (:func:`tipping_axis`; thumb on one end, fingers on the other, as a book is turned over by its
   edges): that axis stays horizontal through the flip, so the jaws never dip under the table; the
   approach, perpendicular to it, is drawn among the directions that point down or sideways at both
   faces (:func:`flip_approaches`).
2. **Place** the grasp type's pre-shaped hand with its grip centre on the object's centre (plus a
   small offset across the approach), palm facing along the approach; back it off along the approach
   until it does not penetrate; close the thumb and the opposing fingers until each touches the
   surface (the SDF), and the idle fingers to contact or their resting curl.
3. **Derive the UMI grasp** from the hand's contacts: the jaws close about the hand's thumb→fingers
   axis through (near) the hand's contact centre, rolled about the approach until the two surface
   points are an antipodal pair within the friction cone, inside the UMI's opening, with the open
   fingers and palm clear of the object (:func:`grasp_through`).

The generator then applies its usual checks (table clearance at both faces, reach, the hand–UMI
centre bound, the oracle's physical validation), so every kept flip is still physically validated.

Most objects are longer than the UMI's 83 mm opening along the axis they tip about, so such holds
rarely exist. **Placed holds** (:func:`placed_hold`, ``flip_grasps="placed"``, draft revision 4) start
instead from the sampled antipodal grasps that are usable at both faces (any closing axis), and put
the hand on one directly, as steps 2 and 3 do: the pre-shape on the grasp's centre with the thumb on
one jaw's side and the palm along its approach, closed to contact, then re-aimed by how far its
contact centre landed from the grasp centre. This replaces fitting the hand by optimisation onto the
grasp's two contacts (``grasp_synthesis.fit_hand``), which holds on the few grasps a flip leaves far
less often (``benchmarks/generation_funnel.py``, draft 4's test objects: 0 of 96 flips planned by the
fit, 12 placed).
"""

from __future__ import annotations

import numpy as np

from h2g_bench.geometry import axis_angle_to_matrix, cross3, make_pose, normalize, transform_points
from h2g_bench.grasping import Grasp, gripper_points, snap_grasp_to_contact
from h2g_bench.grippers import UMI
from h2g_bench.raycast import intersects_location
from h2g_bench.sdf import GridSDF
from h2g_bench.synth.grasp_synthesis import (
    CONTACT_TOL,
    MAX_PENETRATION,
    HandGrasp,
    _opposition,
)
from h2g_bench.synth.hand import (
    FINGER_ORDER,
    GRASP_TYPES,
    HandModel,
    HandPose,
    close_toward,
    open_pose,
    remember,
)
from h2g_bench.synth.observe import hand_contact_centre

FRICTION = 0.15  # as the antipodal sampler (grasping.sample_antipodal)


def tipping_axis(R_start: np.ndarray, R_end: np.ndarray) -> np.ndarray:
    """Unit axis, in the object frame, that is horizontal at both resting rotations: the object tips
    about it from one face onto the other (a turn about the vertical in between changes nothing)."""
    up = np.array([0.0, 0.0, 1.0])
    u1, u2 = R_start.T @ up, R_end.T @ up  # the world's up in the object frame at each face
    a = np.cross(u1, u2)
    if np.linalg.norm(a) < 1e-6:  # opposite faces (a 180° flip): any axis horizontal at the start
        a = np.cross(u1, [1.0, 0.0, 0.0] if abs(u1[0]) < 0.9 else [0.0, 1.0, 0.0])
    return normalize(a)


def flip_axes(points: np.ndarray, R_start: np.ndarray, R_end: np.ndarray, max_span: float,
              n: int = 36) -> list[np.ndarray]:
    """The axes (object frame, unit) the object may tip about from one face onto the other whose span
    over ``points`` the jaws can close across (≤ ``max_span``), narrowest first.

    Between adjacent faces the axis is fixed (:func:`tipping_axis`). Between opposite faces (a 180°
    turn over) every direction horizontal at the start serves, so these are tried at ``n`` angles: a
    person turns a box over about its short side, not about whichever axis comes first. An empty list
    means no hold across the tipping axis fits the UMI's opening.
    """
    up = np.array([0.0, 0.0, 1.0])
    u1, u2 = R_start.T @ up, R_end.T @ up
    if np.linalg.norm(np.cross(u1, u2)) >= 1e-6:
        axes = [tipping_axis(R_start, R_end)]
    else:
        ref = normalize(np.cross(u1, [1.0, 0.0, 0.0] if abs(u1[0]) < 0.9 else [0.0, 1.0, 0.0]))
        phi = np.linspace(0, np.pi, n, endpoint=False)  # an axis and its opposite are the same hold
        axes = list(np.cos(phi)[:, None] * ref + np.sin(phi)[:, None] * np.cross(u1, ref))
    spans = [float(np.ptp(points @ a)) for a in axes]
    order = np.argsort(spans, kind="stable")
    return [axes[i] for i in order if spans[i] <= max_span]


def _chords(obj_mesh, centres: np.ndarray, xs: np.ndarray, reach: float = 0.3) -> list[tuple | None]:
    """Per line through ``centres[k]`` along ``xs[k]``: the object's entry and exit points (with their
    face normals) of the line's inside segment whose midpoint is nearest the centre, or None.

    All lines are cast in one call (a hand-first grasp tries 75 of them; one call each spent most of
    its time in the ray caster's per-call set-up); each line's hits are then taken in the order one
    call for that line alone returns them, so the result is the same, line by line.
    """
    origins = centres - reach * xs
    locs, ray, tri = intersects_location(obj_mesh, origins, xs, multiple_hits=True)
    by_ray = np.argsort(ray, kind="stable")  # each line's hits, in their order (np.flatnonzero(ray == k))
    bounds = np.searchsorted(ray[by_ray], np.arange(len(centres) + 1))
    normals = obj_mesh.face_normals
    out: list[tuple | None] = []
    for k in range(len(centres)):
        sel = by_ray[bounds[k] : bounds[k + 1]]
        if len(sel) < 2:
            out.append(None)
            continue
        lk, tk = locs[sel], tri[sel]
        order = np.argsort((lk - origins[k]) @ xs[k])
        lk, tk = lk[order], tk[order]
        if len(lk) < 4:  # one inside segment: entry, exit
            i, j = 0, 1
        else:
            pairs = [(i, i + 1) for i in range(0, len(lk) - 1, 2)]  # entry, exit, entry, exit, ...
            i, j = min(pairs, key=lambda p: np.linalg.norm(0.5 * (lk[p[0]] + lk[p[1]]) - centres[k]))
        out.append((lk[i], normals[tk[i]], lk[j], normals[tk[j]]))
    return out


def grasp_through(obj_mesh, sdf: GridSDF, centre: np.ndarray, x: np.ndarray, z: np.ndarray,
                  rolls_deg: float = 35.0, shifts_m: float = 0.008, steps: int = 15) -> Grasp | None:
    """The UMI grasp with approach ``z`` (object frame) whose jaws close near ``x`` through a point near
    ``centre``, or None when no usable antipodal pair lies there.

    Jaws settle onto opposite faces: of the chords through ``centre`` (shifted up to ``shifts_m``
    across the closing axis) along ``x`` rolled about the approach by up to ``rolls_deg``, the one
    inside the friction cone whose midpoint is nearest ``centre``; ties go to the more antipodal.
    """
    z = normalize(z - np.dot(z, x) * x)
    cone = np.arctan(FRICTION)
    best = None
    # the lines in the order the search prefers on ties: roll by roll, each shifted across its closing axis
    # (all rolls at once: the same products as one roll at a time, so the same bits)
    rolls = np.radians(np.linspace(-rolls_deg, rolls_deg, steps))
    xrs = axis_angle_to_matrix(z[None] * rolls[:, None]) @ x
    ys = np.cross(z, xrs)  # cross3(z, xr) per roll: the same products and differences
    shifts = np.linspace(-shifts_m, shifts_m, 5)
    axes = np.repeat(xrs, len(shifts), axis=0)
    hits = _chords(obj_mesh, (centre + shifts[None, :, None] * ys[:, None, :]).reshape(-1, 3), axes)
    for xr, hit in zip(axes, hits):
        if hit is None:
            continue
        p1, n1, p2, n2 = hit
        w = float(np.linalg.norm(p2 - p1))
        if not 0.008 <= w <= UMI.max_width - 0.004:
            continue
        # np.clip's value without its wrapper (the cosine is selected, not changed)
        a = max(np.arccos(min(max(np.dot(-n1, xr), -1.0), 1.0)), np.arccos(min(max(np.dot(n2, xr), -1.0), 1.0)))
        if a > cone:
            continue
        mid = 0.5 * (p1 + p2)
        key = (round(float(np.linalg.norm(mid - centre)), 3), a)
        if best is None or key < best[0]:
            best = (key, xr, p1, n1, p2, n2, w, a)
    if best is None:
        return None
    _, x, p1, n1, p2, n2, w, a = best
    T = make_pose(np.stack([x, cross3(z, x), z], axis=1), 0.5 * (p1 + p2))
    fingers, palm = gripper_points(w)
    if np.min(sdf(transform_points(T, fingers))) < 0.001 or np.min(sdf(transform_points(T, palm))) < 0.004:
        return None
    return Grasp(T, w, np.stack([p1, p2]), np.stack([n1, n2]), 1.0 - a / cone)


CLOSE_FRACTIONS = np.linspace(0.0, 1.0, 21)[1:]  # a finger closes in 20 steps, each this share of the rest
_STEPS_MEMO: dict[tuple[str, bytes], np.ndarray] = {}
STEPS_MEMO = 256  # closing paths kept: a grasp type's pre-shape starts most of them (a few per finger)


def closing_steps(angles: dict[str, np.ndarray], finger: str) -> np.ndarray:
    """The 20 joint settings ``finger`` closes through from ``angles`` (20, 4), each step taking its share
    of the way left to fully closed (:func:`close_toward` from the step before); read-only.

    A step depends on the finger's own four angles only, and every placement of one grasp type closes
    its fingers from the same pre-shape, so the path is kept by those angles' bits (the same steps)."""
    def path() -> np.ndarray:
        cur, out = dict(angles), []
        for c in CLOSE_FRACTIONS:
            cur[finger] = close_toward(HandPose(cur), finger, c)
            out.append(cur[finger])
        return np.stack(out)

    key = (finger, np.asarray(angles[finger], dtype=np.float64).tobytes())
    return remember(_STEPS_MEMO, key, STEPS_MEMO, path)


def _later_steps_points(hand: HandModel, finger: str, steps: np.ndarray) -> np.ndarray:
    """``finger``'s points at steps 2–20 of a closing path, stacked (read-only; kept on the hand by the
    path's first step, which with the finger fixes the path)."""
    return remember(hand.closing_memo, (finger, steps[0].tobytes()), STEPS_MEMO,
                     lambda: np.concatenate([hand.points(HandPose({finger: a}), finger=finger) for a in steps[1:]]))


def close_finger(hand: HandModel, sdf: GridSDF, T: np.ndarray, angles: dict[str, np.ndarray], finger: str,
                 active: bool) -> np.ndarray:
    """The joints ``finger`` of the hand at pose ``T`` (object frame) closes to from ``angles``: through
    :func:`closing_steps` up to the last step clear of the object (an idle finger: resting there, or
    fully closed); an ``active`` one then bisects into that last step, to its first touch within ~1/32
    of the step, not a step past it.

    The search's answer is the step-by-step search's, bit for bit, with two SDF queries instead of up to
    20: half the fingers touch at the first step and the rest mostly close all the way untouched, so the
    first step is queried alone and the other 19 together (the steps do not depend on the clearances
    before them, and a query's values are per point). The 19 are moved as one stacked array: BLAS places
    each row of ``p @ R.T`` by the same products whatever the rows around it, for every block of two or
    more rows (a finger has dozens; a one-row block takes another kernel, so those are moved one by one).
    ``tests/test_generator_fast_paths.py`` checks both against the step-by-step search."""
    def gaps(points: np.ndarray, n_steps: int) -> np.ndarray:  # the clearance at each of n_steps stacked steps
        return sdf(transform_points(T, points)).reshape(n_steps, -1).min(axis=1)

    def one(a: np.ndarray) -> np.ndarray:
        return hand.points(HandPose({finger: a}), finger=finger)

    steps = closing_steps(angles, finger)
    first = one(steps[0])
    touch = None
    if gaps(first, 1)[0] < CONTACT_TOL:
        touch = 0
    else:
        if len(first) >= 2:
            later = gaps(_later_steps_points(hand, finger, steps), len(steps) - 1)
        else:  # pragma: no cover - a hand sampled with very few points (GeneratorConfig.hand_points)
            later = np.array([gaps(one(a), 1)[0] for a in steps[1:]])
        hit = np.flatnonzero(later < CONTACT_TOL)
        if len(hit):
            touch = 1 + int(hit[0])
    if touch is None:
        return steps[-1]
    last_clear = steps[touch - 1] if touch else angles[finger]
    if not active:
        return last_clear
    lo, hi = np.asarray(last_clear, float), steps[touch]
    for _ in range(5):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if gaps(one(mid), 1)[0] < CONTACT_TOL else (mid, hi)
    return hi


def place_hand(hand: HandModel, grasp_type: str, sdf: GridSDF, aim: np.ndarray,
               x: np.ndarray, z: np.ndarray, spread: float = 0.0) -> tuple[HandGrasp | None, str]:
    """The pre-shaped hand with its grip centre on ``aim``, thumb→fingers along ``x``, palm facing
    along ``z`` (object frame), backed off until clear and closed to contact; (hand grasp, "") or
    (None, why not). ``spread`` > 0 opens the thumb and the opposing fingers that fraction wider than
    the pre-shape first, as a hand opens wider for a wide object."""
    pose0 = open_pose(grasp_type)
    if spread > 0:
        act = ("thumb", *GRASP_TYPES[grasp_type]["opposing"])
        pose0 = HandPose({f: close_toward(pose0, f, -spread) if f in act else pose0.angles[f] for f in FINGER_ORDER})
    centre_h, axis_h = _opposition(hand, pose0, grasp_type)
    palm_h = np.array([0.0, 0.0, -1.0])  # the palm faces −z of the hand frame
    b_h = normalize(palm_h - np.dot(palm_h, axis_h) * axis_h)
    Bh = np.stack([axis_h, b_h, cross3(axis_h, b_h)], axis=1)
    Bo = np.stack([x, z, cross3(x, z)], axis=1)
    R = Bo @ Bh.T
    T = make_pose(R, aim - R @ centre_h)
    pts = hand.points(pose0)
    for _ in range(40):  # back off along −z until the open hand is clear of the object
        if np.min(sdf(transform_points(T, pts))) > -0.002:
            break
        T[:3, 3] -= 0.004 * z
    else:
        return None, "the open hand cannot clear the object"
    opp = GRASP_TYPES[grasp_type]["opposing"]
    angles = dict(pose0.angles)

    for f in FINGER_ORDER:  # close each finger until it touches (active) or to contact / resting curl (idle)
        angles[f] = close_finger(hand, sdf, T, angles, f, active=f in ("thumb", *opp))
    final = HandPose(angles)
    d = sdf(transform_points(T, hand.points(final)))
    if np.min(d) < -MAX_PENETRATION:
        return None, "penetrates deeper than soft tissue compresses"
    touching = tuple(f for f in FINGER_ORDER if np.min(d[hand.finger_mask(f)]) < 0.004)
    if "thumb" not in touching:
        return None, "the thumb does not touch"
    if not any(f in touching for f in opp):
        return None, "no opposing finger touches"
    return HandGrasp(grasp_type, T, final, touching), ""


def placed_hold(obj, hand: HandModel, grasp_type: str, grasp: Grasp, rng: np.random.Generator,
                max_offset: float, reaims: int = 3,
                keep_best: bool = False) -> tuple[HandGrasp | None, Grasp | None, np.ndarray | None, str]:
    """(hand grasp, UMI grasp, the hand's contact centre, "") for a demonstrator holding the region of
    ``grasp`` (an antipodal UMI grasp), or (None, None, None, why not).

    The hand is placed directly (:func:`place_hand`: thumb on one jaw's side, drawn first and then
    the other, palm along the approach) rather than optimised onto the two contacts, and re-aimed up
    to ``reaims`` times by the distance its contact centre landed from the grasp centre, as a person
    corrects a hold toward the spot they meant. The UMI operator then imitates the hand: jaws through
    the hand's contact centre (:func:`grasp_through`) where an antipodal pair lies there within
    ``max_offset``, else ``grasp`` slid toward it (:func:`~h2g_bench.grasping.snap_grasp_to_contact`). The caller
    checks the centre bound, the table and the reach.

    ``keep_best`` (GeneratorConfig.hold_keep_best, an experiment): a re-aim that lands further from the grasp centre
    does not end the search; every re-aim steps from the last landing, and the hold that landed nearest is
    kept. Revision 5 (False) stops at the first re-aim that does not land nearer.
    """
    centre = grasp.T_obj_tcp[:3, 3]
    x0, z = grasp.T_obj_tcp[:3, 0], grasp.T_obj_tcp[:3, 2]
    first = float(rng.choice([-1.0, 1.0]))
    hg, why, x = None, "no try", x0
    spread = 0.0
    for spread, sign in ((0.0, first), (0.0, -first), (0.4, first)):
        x = sign * x0
        hg, why = place_hand(hand, grasp_type, obj.sdf, centre, x, z, spread)
        if hg is not None:
            break
    if hg is None:
        return None, None, None, why

    def contact(h: HandGrasp) -> np.ndarray | None:
        return hand_contact_centre(transform_points(h.T_obj_hand, hand.points(h.pose)), obj.points)

    c = contact(hg)
    if c is None:
        return None, None, None, "no contact"
    hg, c = _reaim(hand, grasp_type, obj.sdf, centre, x, z, spread, hg, c, contact, reaims, max_offset, keep_best)
    umi = grasp_through(obj.mesh, obj.sdf, c, x, z)
    if umi is None or np.linalg.norm(c - umi.T_obj_tcp[:3, 3]) > max_offset:
        slid = snap_grasp_to_contact(obj.mesh, obj.sdf, grasp, c)
        if umi is None or np.linalg.norm(c - slid.T_obj_tcp[:3, 3]) <= max_offset:
            umi = slid
    return hg, umi, c, ""


def _reaim(hand: HandModel, grasp_type: str, sdf: GridSDF, centre: np.ndarray, x: np.ndarray, z: np.ndarray,
           spread: float, hg: HandGrasp, c: np.ndarray, contact, reaims: int, max_offset: float,
           keep_best: bool) -> tuple[HandGrasp, np.ndarray]:
    """:func:`placed_hold`'s re-aims: up to ``reaims``, each by how far the last one landed from ``centre``,
    until one lands within half of ``max_offset``; the (hand grasp, contact centre) that landed nearest. A
    placement that fails ends them (the same aim would fail again), and so, unless ``keep_best``, does one
    that lands no nearer than the last (then the last landing is the nearest)."""
    best, aim, last = (float(np.linalg.norm(centre - c)), hg, c), centre.copy(), c
    for _ in range(reaims):
        if best[0] <= 0.5 * max_offset:
            break
        miss = centre - last
        hg2, _ = place_hand(hand, grasp_type, sdf, aim + miss, x, z, spread)
        c2 = None if hg2 is None else contact(hg2)
        if c2 is None:
            break
        d2 = float(np.linalg.norm(centre - c2))
        if not keep_best and d2 >= np.linalg.norm(miss):
            break
        aim, last = aim + miss, c2
        if d2 < best[0]:
            best = (d2, hg2, c2)
    return best[1], best[2]


def flip_approaches(R_start: np.ndarray, R_end: np.ndarray, x: np.ndarray, n: int = 36,
                    max_up: float = 0.2) -> np.ndarray:
    """Approach directions (object frame, unit, ⟂ ``x``) that do not point up at either resting
    rotation (world-up component ≤ ``max_up`` at both), those pointing down most at both first: a
    hold a hand can take before and after the flip."""
    up = np.array([0.0, 0.0, 1.0])
    u1, u2 = R_start.T @ up, R_end.T @ up
    ref = normalize(np.cross(x, [1.0, 0.0, 0.0] if abs(x[0]) < 0.9 else [0.0, 1.0, 0.0]))
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    zs = np.cos(phi)[:, None] * ref + np.sin(phi)[:, None] * np.cross(x, ref)
    worst = np.maximum(zs @ u1, zs @ u2)
    order = np.argsort(worst, kind="stable")  # most downward at both faces first
    return zs[order][worst[order] <= max_up]


def hand_first_flip_grasp(obj, hand: HandModel, grasp_type: str, R_start: np.ndarray, R_end: np.ndarray,
                          rng: np.random.Generator, tries: int = 12,
                          axes: list[np.ndarray] | None = None) -> tuple[HandGrasp | None, Grasp | None,
                                                                         np.ndarray | None, str]:
    """(hand grasp, UMI grasp, the hand's contact centre, "") for a flip between the resting rotations
    ``R_start`` and ``R_end``, or (None, None, None, why the last try failed).

    The hand closes along the axis the object tips about (thumb on one end, fingers on the other, as a
    book is turned over by its edges): that axis stays horizontal through the flip, and the approach,
    perpendicular to it, is drawn among those pointing down or sideways at both faces. ``axes``
    (:func:`flip_axes`) are the tipping axes to draw from, narrowest first; by default the one
    :func:`tipping_axis` gives."""
    axes = axes or [tipping_axis(R_start, R_end)]
    centre = 0.5 * (obj.points.min(0) + obj.points.max(0))
    why = "no try"
    for _ in range(tries):
        x = axes[int(rng.integers(min(len(axes), 3)))] * rng.choice([-1.0, 1.0])
        zs = flip_approaches(R_start, R_end, x)
        if not len(zs):
            return None, None, None, "no approach clears the table at both faces"
        z = zs[int(rng.integers(min(len(zs), 5)))]  # among the five that point down most at both faces
        aim = centre + 0.01 * rng.normal(size=3) * (1.0 - np.abs(x))  # off-centre across the closing axis
        hg, why = place_hand(hand, grasp_type, obj.sdf, aim, x, z)
        if hg is None:
            continue
        pts = transform_points(hg.T_obj_hand, hand.points(hg.pose))
        c = hand_contact_centre(pts, obj.points)
        if c is None:
            why = "no contact"
            continue
        grasp = grasp_through(obj.mesh, obj.sdf, c, x, z)
        if grasp is None:
            why = "no UMI grasp through the hand's contact centre"
            continue
        return hg, grasp, c, ""
    return None, None, None, why


__all__ = ["flip_approaches", "flip_axes", "grasp_through", "hand_first_flip_grasp", "place_hand", "placed_hold",
           "tipping_axis"]
