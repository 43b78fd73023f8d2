"""Flip grasp synthesis (issue 19 item 2): hand-first holds (opt-in, ``flip_grasps="hand_first"``) and
holds placed on a grasp usable at both faces (``flip_grasps="placed"``, draft revision 4)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from h2g_bench.geometry import transform_points
from h2g_bench.grasping import table_feasible_grasps
from h2g_bench.synth.generator import GeneratorConfig, ObjectAsset, grasps_fitting_face
from h2g_bench.synth.hand import HandModel
from h2g_bench.synth.hand_first import flip_approaches, grasp_through, hand_first_flip_grasp, tipping_axis

UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def box() -> ObjectAsset:
    return ObjectAsset.build("box", "toys", "box", trimesh.creation.box((0.07, 0.045, 0.03)), seed=0, n_points=1024)


def test_the_tipping_axis_is_horizontal_at_both_faces_and_approaches_never_point_up(box):
    assert len(box.stable) >= 2
    R1, R2 = box.stable[0], box.stable[1]
    a = tipping_axis(R1, R2)
    assert abs((R1 @ a) @ UP) < 1e-6 and abs((R2 @ a) @ UP) < 1e-6
    zs = flip_approaches(R1, R2, a)
    assert len(zs) and np.allclose(zs @ a, 0, atol=1e-9)
    assert np.all((zs @ (R1.T @ UP)) <= 0.2) and np.all((zs @ (R2.T @ UP)) <= 0.2)
    worst = np.maximum(zs @ (R1.T @ UP), zs @ (R2.T @ UP))
    assert np.all(np.diff(worst) >= 0)  # most downward at both faces first


def test_the_derived_umi_grasp_closes_on_opposite_faces_through_the_given_point(box):
    x, z = np.array([1.0, 0, 0]), np.array([0, 0, -1.0])
    g = grasp_through(box.mesh, box.sdf, np.array([0.002, 0.004, 0.0]), x, z)
    assert g is not None and g.width == pytest.approx(0.07, abs=1e-6) and g.quality > 0.9
    assert np.allclose(np.abs(g.contacts[:, 0]), 0.035, atol=1e-6)
    assert np.allclose(g.T_obj_tcp[:3, 2], z, atol=1e-6)
    assert grasp_through(box.mesh, box.sdf, np.zeros(3), np.array([0, 0, 1.0]), np.array([1.0, 0, 0])) is not None
    assert grasp_through(box.mesh, box.sdf, np.array([0.5, 0.5, 0.5]), x, z) is None  # the line misses the object


def test_a_hand_first_flip_hold_closes_about_the_tipping_axis(box):
    hand = HandModel(0.19, "right", 778, seed=0)
    rng = np.random.default_rng(3)
    a = tipping_axis(box.stable[0], box.stable[1])
    found = 0
    for _ in range(6):
        hg, g, c, why = hand_first_flip_grasp(box, hand, "pinch", box.stable[0], box.stable[1], rng)
        if hg is None:
            assert why
            continue
        found += 1
        assert abs(g.T_obj_tcp[:3, 0] @ a) > np.cos(np.radians(36))  # the jaws close about the tipping axis
        assert "thumb" in hg.touching and np.linalg.norm(c - g.T_obj_tcp[:3, 3]) < 0.03
    assert found >= 2


@pytest.mark.parametrize("mode", ["hand_first", "placed"])
def test_the_generator_keeps_only_holds_usable_at_both_faces_and_reached(box, mode):
    from dataclasses import replace

    from h2g_bench.synth.generator import Rejected, _hand_first_flip, _placed_flip
    from h2g_bench.synth.suites import generator_config

    cfg = replace(generator_config(4), flip_grasps=mode)
    plan = {"hand_first": _hand_first_flip, "placed": _placed_flip}[mode]
    hand = HandModel(0.19, "right", 778, seed=0)
    kept = 0
    for seed in range(8):
        O1 = box.resting_pose(0, 0.3 * seed, (0.40, 0.12))
        try:
            k2, arm, hg, g, c = plan(box, hand, 0, O1, 0.1, np.random.default_rng(seed), cfg)
        except Rejected as e:
            assert str(e).startswith(("hand-first flip:", "placed flip:", "no grasp"))
            continue
        kept += 1
        assert k2 != 0 and arm in ("left", "right")
        assert table_feasible_grasps(O1, [g]) and grasps_fitting_face(box, [g], k2)
        assert np.linalg.norm(c - g.T_obj_tcp[:3, 3]) <= cfg.max_centre_offset
    assert kept >= (1 if mode == "hand_first" else 2)


def test_a_placed_start_hold_is_usable_at_the_start_within_the_bound_and_reached(box):
    """start_grasps="placed" (revision 5): the other motions' holds are placed like a flip's, on
    grasps an arm reaches, and kept only where the pair is within the centre bound and still reached."""
    from dataclasses import replace

    from h2g_bench.sim.kinematics import arm_kinematics
    from h2g_bench.synth.generator import GeneratorConfig, Rejected, _placed_start_grasp, _pregrasp
    from h2g_bench.synth.suites import generator_config

    cfg = replace(generator_config(4), start_grasps="placed", ik_stall_iters=10)
    hand = HandModel(0.19, "right", 778, seed=0)
    kept = 0
    for seed in range(6):
        O1 = box.resting_pose(0, 0.5 * seed, (0.40, 0.12))
        try:
            k2, arm, hg, g, c = _placed_start_grasp(box, hand, 0.1, np.random.default_rng(seed), cfg, O1)
        except Rejected as e:
            assert str(e).startswith(("placed hold:", "no grasp"))
            continue
        kept += 1
        assert k2 is None and hg is not None and table_feasible_grasps(O1, [g])
        assert np.linalg.norm(c - g.T_obj_tcp[:3, 3]) <= cfg.max_centre_offset
        W = O1 @ g.T_obj_tcp
        assert all(arm_kinematics(arm).ik(T, None, restarts=4, rng=np.random.default_rng(0)).success
                   for T in (W, _pregrasp(W)))
    assert kept >= 3
    with pytest.raises(ValueError, match="start_grasps"):
        GeneratorConfig(start_grasps="fitted")
    with pytest.raises(ValueError, match="start_grasp_tries"):
        GeneratorConfig(start_grasp_tries=0)


def test_a_turn_over_tips_about_the_narrowest_horizontal_axis(box):
    from h2g_bench.synth.hand_first import flip_axes

    k_down, k_up = 0, 1  # the box on its largest face and upside down: every horizontal axis serves
    assert np.allclose(box.stable[k_down].T @ UP, -(box.stable[k_up].T @ UP), atol=1e-6)
    axes = flip_axes(box.points, box.stable[k_down], box.stable[k_up], 0.079)
    spans = [np.ptp(box.points @ a) for a in axes]
    assert spans == sorted(spans) and abs(abs(axes[0][1]) - 1.0) < 1e-6  # the 45 mm side, not the 70 mm one
    assert all(abs((box.stable[k_down] @ a) @ UP) < 1e-9 for a in axes)
    # between adjacent faces the axis is the one both faces keep horizontal, and only if the jaws span it
    side = next(k for k in range(len(box.stable)) if abs((box.stable[k].T @ UP)[1]) > 0.99)
    (a,) = flip_axes(box.points, box.stable[k_down], box.stable[side], 0.079)
    assert np.allclose(np.abs(a), np.abs(tipping_axis(box.stable[k_down], box.stable[side])))
    assert flip_axes(box.points, box.stable[k_down], box.stable[side], 0.06) == []  # 70 mm > 60 mm


def test_closing_fingers_stop_at_the_first_touch(box):
    from h2g_bench.synth.grasp_synthesis import CONTACT_TOL
    from h2g_bench.synth.hand import GRASP_TYPES
    from h2g_bench.synth.hand_first import place_hand

    hand = HandModel(0.19, "right", 778, seed=0)
    x, z = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0])  # across the 45 mm side, from above
    placed = 0
    for gtype in ("pinch", "tripod", "power"):
        hg, why = place_hand(hand, gtype, box.sdf, np.zeros(3), x, z)
        if hg is None:
            continue
        placed += 1
        for f in ("thumb", *GRASP_TYPES[gtype]["opposing"]):
            gap = np.min(box.sdf(transform_points(hg.T_obj_hand, hand.points(hg.pose, finger=f))))
            if f in hg.touching:  # touching, and not pushed a closing step into the object
                assert -0.002 < gap < CONTACT_TOL + 1e-9, (gtype, f, gap)
    assert placed >= 2


def test_a_placed_hold_pairs_the_hand_with_a_grasp_usable_at_both_faces(box):
    from h2g_bench.synth.hand_first import placed_hold

    hand = HandModel(0.19, "right", 778, seed=0)
    both = grasps_fitting_face(box, grasps_fitting_face(box, box.grasps, 0), 2)
    assert both
    rng = np.random.default_rng(0)
    held = 0
    for g in both[:6]:
        hg, umi, c, why = placed_hold(box, hand, "pinch", g, rng, 0.008)
        if hg is None:
            assert why
            continue
        held += 1
        assert "thumb" in hg.touching
        assert abs(umi.T_obj_tcp[:3, 2] @ g.T_obj_tcp[:3, 2]) > 0.99  # the UMI keeps the grasp's approach
        assert np.linalg.norm(c - g.T_obj_tcp[:3, 3]) < 0.05  # the hand holds the grasp's region
    assert held >= 3


@pytest.mark.slow
def test_a_placed_flip_episode_is_generated_and_passes_the_oracle_replay():
    """End to end on an evaluation object of the suites (test-003, a drawer): draft 4 asked for a flip
    plans one within a few takes, landing on another resting face, paired above the similarity
    threshold, and the simulated robot replays it onto the target, as every kept evaluation case must."""
    from h2g_bench.synth.generator import Rejected, derive_seed, generate_episode
    from h2g_bench.synth.objects import make_object
    from h2g_bench.synth.suites import SUITES, generator_config, oracle_replay, plan_units

    cfg = generator_config(4)
    assert cfg.flip_grasps == "placed"
    unit = next(u for u in plan_units(SUITES["full"]) if u.object_id == "test-003")
    family, mesh = make_object(unit.category, np.random.default_rng(derive_seed(unit.seed, "mesh", 0)))
    asset = ObjectAsset.build(unit.object_id, unit.category, family, mesh, derive_seed(unit.seed, "asset", 0),
                              cfg.object_points)
    slot = unit.slots[0]
    kept, tried = [], 0
    for attempt in range(8):
        tried += 1
        try:
            ep = generate_episode(asset, slot.demonstrator, slot.viewpoint, "test-003-00",
                                  derive_seed(unit.seed, 0, 0, attempt), cfg, kind="flip")
        except Rejected:
            continue
        assert ep.extra["motion"] == "flip"
        R0, R1 = ep.start_pose[:3, :3], ep.target_pose[:3, :3]
        assert abs((R0.T @ UP) @ (R1.T @ UP)) < 0.9  # another face is down: not a turn about the vertical
        assert ep.attrs["pair_similarity"] >= cfg.similarity_threshold
        kept.append(oracle_replay(ep, mesh, as_run=True))
        if any(r["valid"] for r in kept):
            break
    assert kept, f"no flip in {tried} takes"
    assert any(r["valid"] for r in kept), kept  # the robot executes it: the object lands on the target


def test_flip_partners_are_the_faces_one_grasp_holds_across(box):
    p = box.flip_partners()
    assert set(p) == set(range(len(box.stable))) and box.can_flip()
    for k, partners in p.items():
        for j in range(len(box.stable)):
            if j == k:
                continue
            both = grasps_fitting_face(box, grasps_fitting_face(box, box.grasps, k), j)
            assert (j in partners) == bool(both), (k, j)
    ball = ObjectAsset.build("ball", "toys", "ball", trimesh.creation.icosphere(3, 0.03), seed=0, n_points=512)
    assert len(ball.stable) == 1 and not ball.can_flip()  # one resting face: nothing to flip onto
    # a flip tips the object: the box's side faces are 90° from its top and bottom, 180° from each other
    assert box.tilt_deg(0, 2) == pytest.approx(90.0) and box.tilt_deg(2, 3) == pytest.approx(180.0)
    assert all(box.tilt_deg(k, j) >= 100 for k, js in box.flip_partners(100.0).items() for j in js)
    assert box.flip_partners(100.0)[2] == [3] and box.flip_partners(100.0)[0] == []


def test_objects_that_can_flip_are_asked_for_flips_at_the_capable_share_others_never():
    from collections import Counter

    from h2g_bench.synth.generator import capable_mix
    from h2g_bench.synth.suites import SUITES, generator_config, plan_units, slot_motion

    cfg = generator_config(4)
    assert cfg.flip_capable_share > cfg.motion_mix["flip"] and cfg.slot_motion_takes > 0
    yes, no = capable_mix(cfg, True), capable_mix(cfg, False)
    assert yes["flip"] == cfg.flip_capable_share and no["flip"] == 0.0
    for mix in (yes, no):
        assert sum(mix.values()) == pytest.approx(1.0)
        assert mix["in_plane"] / mix["transfer"] == pytest.approx(cfg.motion_mix["in_plane"] / cfg.motion_mix["transfer"])
    units = plan_units(SUITES["mini"])
    with pytest.raises(ValueError, match="can flip"):
        slot_motion(units[0], 0, cfg)
    for can, mix in ((True, yes), (False, no)):
        kinds = [slot_motion(u, i, cfg, 0, can) for u in units for i in range(len(u.slots))]
        share = {k: n / len(kinds) for k, n in Counter(kinds).items()}
        for k, p in mix.items():  # ~450 slots: 4 binomial standard deviations
            assert abs(share.get(k, 0.0) - p) <= 4 * np.sqrt(p * (1 - p) / len(kinds)), (can, k, share)
    assert all(slot_motion(u, 0, cfg, cfg.slot_motion_takes, True) is None for u in units[:5])


def test_a_placed_flip_starts_on_a_face_it_can_be_flipped_from(box, monkeypatch):
    import h2g_bench.synth.generator as gen
    from h2g_bench.synth.suites import generator_config

    cfg = generator_config(4)
    hand = HandModel(0.19, "right", 778, seed=0)
    asset = ObjectAsset(**{f: getattr(box, f) for f in ("object_id", "category", "family", "mesh", "sdf", "points",
                                                        "normals", "stable", "stable_prob", "grasps")})
    asset.__dict__["_flip_partners"] = {cfg.flip_min_tilt_deg: {0: [], 1: [], 2: [3], 3: [2]}}  # only the sides
    started = []

    def capture(obj, hand_, k1, *args):
        started.append(k1)
        raise gen.Rejected("placed flip: captured")

    monkeypatch.setattr(gen, "_placed_flip", capture)
    for seed in range(40):
        with pytest.raises(gen.Rejected):
            gen._plan_task(asset, hand, "flip", 0.1, np.random.default_rng(seed), cfg)
    assert set(started) == {2, 3}  # faces 0 and 1 are the likelier rest (p 0.32 each), never drawn


def test_lines_cast_together_find_each_lines_chord_as_when_cast_alone():
    """grasp_through casts its 75 lines in one ray query; each line's chord must be the one a query
    of that line alone finds, on a non-convex object whose lines cross it more than once."""
    from h2g_bench.geometry import normalize
    from h2g_bench.synth.hand_first import _chords

    ring = trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=0.03)
    rng = np.random.default_rng(0)
    centres, xs = rng.normal(size=(60, 3)) * 0.025, normalize(rng.normal(size=(60, 3)))
    together = _chords(ring, centres, xs)
    alone = [_chords(ring, c[None], x[None])[0] for c, x in zip(centres, xs)]
    assert sum(h is not None for h in together) > 20
    for a, b in zip(together, alone):
        assert (a is None) == (b is None)
        assert a is None or all(np.array_equal(p, q) for p, q in zip(a, b))


def test_keep_best_re_aims_go_on_past_a_worse_landing_and_keep_the_nearest(monkeypatch):
    """GeneratorConfig.hold_keep_best: each re-aim steps from the last landing, a worse one does not end the
    search, the nearest landing is kept, and a placement that fails ends it (the same aim would fail again)."""
    import numpy as np

    from h2g_bench.synth import hand_first

    centre = np.zeros(3)
    landings = iter([np.array([0.03, 0, 0]), np.array([0.002, 0, 0]), np.array([0.02, 0, 0])])
    aims = []

    def place(_hand, _gtype, _sdf, aim, _x, _z, _spread):
        aims.append(aim.copy())
        return next(landings, None), ""

    monkeypatch.setattr(hand_first, "place_hand", place)
    first = np.array([0.01, 0, 0])  # the first placement landed 10 mm off
    hg, c = hand_first._reaim(None, "tripod", None, centre, None, None, 0.0, "first", first,
                                        lambda h: h, reaims=6, max_offset=0.0065, keep_best=True)
    # 30 mm (worse: revision 5 would stop here), then 2 mm (within half the bound: the search ends there)
    assert [round(a[0], 4) for a in aims] == [-0.01, -0.04]
    assert hg is not None and np.allclose(c, [0.002, 0, 0])
    landings = iter([np.array([0.03, 0, 0])])  # then a failed placement: the worse landing is not kept
    aims.clear()
    hg, c = hand_first._reaim(None, "tripod", None, centre, None, None, 0.0, "first", first,
                                        lambda h: h, reaims=6, max_offset=0.0065, keep_best=True)
    assert len(aims) == 2 and hg == "first" and np.allclose(c, first)


def test_a_placed_hold_is_not_tried_on_a_grasp_the_table_backed_off_further_than_the_bound(box, monkeypatch):
    """GeneratorConfig.hold_max_backoff (draft revision 6): the hand aims at a grasp's TCP, which the table
    back-off moves off the object, so a grasp backed off further than the bound gets no hand
    (``hold_far_backoff="skip"``) or its hand after every other grasp's (``"last"``); without a bound the
    backed-off ones are tried among the rest."""
    from dataclasses import replace

    from h2g_bench.grasping import _table_feasibility
    from h2g_bench.synth import generator, hand_first

    O1 = box.resting_pose(0, 0.3, (0.35, 0.0))
    feasible = table_feasible_grasps(O1, box.grasps)
    back = np.array([generator._backoff(g) for g in feasible])
    ok, shift = _table_feasibility(O1, box.grasps, 0.03)
    assert np.allclose(back, shift[ok], atol=1e-9)  # the back-off measured is the table's shift
    assert np.all(back[shift[ok] == 0] == 0)  # a grasp not backed off sits on its contacts' midpoint
    assert (back > 0.01).any() and (back <= 0.01).any()
    tried: list[float] = []

    def placed_hold(obj, hand, grasp_type, grasp, *args, **kwargs):
        tried.append(generator._backoff(grasp))
        return None, None, None, "not placed here"

    monkeypatch.setattr(hand_first, "placed_hold", placed_hold)
    hand = HandModel(0.19, "right", 778, seed=0)
    near = int((back <= 0.01).sum())
    for bound, far in ((None, "skip"), (0.01, "skip"), (0.01, "last")):
        tried.clear()
        cfg = replace(GeneratorConfig(), hold_max_backoff=bound, hold_far_backoff=far)
        found, why = generator._placed_hold_on(box, hand, feasible, O1, None, 0.1, np.random.default_rng(0), cfg,
                                               len(feasible), False)
        assert found is None and why == "not placed here"
        if bound is None:  # in the permutation's order, backed-off ones among the first
            assert len(tried) == len(feasible) and max(tried[:near]) > 0.01
        elif far == "skip":
            assert len(tried) == near and max(tried) <= bound
        else:
            assert len(tried) == len(feasible) and max(tried[:near]) <= bound < min(tried[near:])
    with pytest.raises(ValueError, match="hold_max_backoff"):
        GeneratorConfig(hold_max_backoff=-0.01)
    with pytest.raises(ValueError, match="hold_far_backoff"):
        GeneratorConfig(hold_far_backoff="first")
