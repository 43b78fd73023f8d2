"""H2G-Synth: determinism, validity, splits, calibration and the oracle-feasibility definition."""

import json
from dataclasses import replace

import numpy as np
import pytest

from h2g_bench.data.io import episode_to_arrays, npz_bytes
from h2g_bench.data.schema import validate_episode
from h2g_bench.metrics import trajectory_similarity
from h2g_bench.synth.generator import Demonstrator, GeneratorConfig, ObjectAsset, Rejected, derive_seed, generate_episode
from h2g_bench.synth.objects import CATEGORY_SHARES, make_object
from h2g_bench.synth.observe import contact_map
from h2g_bench.synth.suites import SUITES, plan_units


def _one_episode(seed):
    rng = np.random.default_rng(7)
    fam, mesh = make_object("necessities", rng)
    obj = ObjectAsset.build("obj", "necessities", fam, mesh, 7)
    for attempt in range(10):
        try:
            return generate_episode(obj, Demonstrator("D01", "adult_male", 0.19), "exo_topdown", "e",
                                    derive_seed(seed, attempt), GeneratorConfig())
        except Rejected:
            continue
    pytest.skip("no episode in 10 attempts for this object")


def test_same_seed_same_bytes():
    a, b = _one_episode(1), _one_episode(1)
    assert npz_bytes(episode_to_arrays(a)) == npz_bytes(episode_to_arrays(b))


def test_every_smoke_episode_is_valid_and_consistent(smoke):
    for eid in smoke.episode_ids():
        ep = smoke.load(eid)  # schema-validated on load
        validate_episode(ep)
        a, b = ep.attrs["grasp_index"], ep.attrs["release_index"]
        umi = ep.arrays["gripper_poses"][a : b + 1, :3, 3]
        ts = trajectory_similarity(umi, ep.manipulation_contact_centre())
        assert ts == pytest.approx(ep.attrs["pair_similarity"], abs=1e-9)
        assert ts >= 0.9
        # the object rests on its start / target pose at the ends of the UMI manipulation
        np.testing.assert_allclose(ep.truth["object_poses"][0], ep.start_pose, atol=1e-9)


def test_no_object_is_shared_between_train_and_test(smoke):
    rows = smoke.rows.values()
    by_split = {}
    for r in rows:
        by_split.setdefault(r["split"], set()).add(r["object_id"])
    train = by_split.get("train", set()) | by_split.get("val", set())
    for s in ("test", "hand-scale", "viewpoint"):
        assert not (train & by_split.get(s, set()))


@pytest.mark.parametrize("suite", ["mini", "full"])
def test_category_mix_within_two_points_of_the_paper(suite):
    units = plan_units(SUITES[suite])
    for group in ("test", "train"):
        cats = [u.category for u in units if u.object_id.startswith(group)]
        for c, share in CATEGORY_SHARES.items():
            assert abs(100 * cats.count(c) / len(cats) - 100 * share) <= 2.0, (group, c)


def test_mini_and_full_share_their_evaluation_splits():
    mini = [u for u in plan_units(SUITES["mini"]) if u.object_id.startswith("test")]
    full = [u for u in plan_units(SUITES["full"]) if u.object_id.startswith("test")]
    assert mini == full
    slots = [s for u in mini for s in u.slots]
    assert sum(s.split == "test" for s in slots) == 186 and len(mini) == 40
    assert sum(s.split == "hand-scale" for s in slots) == 36
    assert sum(s.split == "viewpoint" for s in slots) == 80


def test_contact_map_matches_the_formula_on_a_hand_made_case():
    obj = np.array([[0.0, 0, 0], [0.01, 0, 0], [0.05, 0, 0]])
    hand = np.array([[0.0, 0, 0.005]])
    m = contact_map(obj, hand, d_max=0.02)
    d = np.linalg.norm(obj - hand, axis=1)
    np.testing.assert_allclose(m, np.clip(1 - d / 0.02, 0, 1))
    assert m[0] == pytest.approx(0.75) and m[2] == 0.0


def test_observed_hand_has_the_configured_noise(smoke):
    errs = []
    for eid in smoke.episode_ids():
        ep = smoke.load(eid)
        if ep.demonstrator == "child":
            continue  # the estimator's shape prior also rescales children's hands
        d = np.linalg.norm(ep.arrays["hand_keypoints"] - ep.truth["hand_keypoints"], axis=-1)
        errs.append(d.mean())
    mean_mm = 1000 * float(np.mean(errs))
    # articulation ~6 mm + placement (4 mm lateral, 10 mm depth) + jitter: ~8–16 mm per joint
    assert 5.0 < mean_mm < 25.0


def test_oracle_succeeds_on_every_evaluation_episode_of_smoke(smoke):
    for split in ("test", "hand-scale", "viewpoint"):
        for eid in smoke.episode_ids(split):
            assert smoke.rows[eid]["flagged"] == "0"
            rec = smoke.load(eid).extra["oracle_replay"]
            assert rec["valid"] and rec["success"]


def _run_unit_keeping(unit, cfg, good: set[int], root, monkeypatch, seen: list | None = None) -> dict:
    """_run_unit where a take is kept exactly when its seed is in ``good`` (and passes the oracle),
    each take's seed appended to ``seen``."""
    import h2g_bench.synth.suites as suites

    template = _one_episode(3)

    def fake_generate(asset, demonstrator, viewpoint, ep_id, seed, cfg_, kind=None):
        if seen is not None:
            seen.append(seed)
        if seed not in good:
            raise Rejected("no reachable flip motion")
        return template

    monkeypatch.setattr(suites, "generate_episode", fake_generate)
    monkeypatch.setattr(suites, "oracle_replay", lambda ep, mesh, as_run=True, env=None: {"valid": True, "success": True})
    return suites._run_unit((unit, str(root), cfg.to_json()))


def test_an_empty_evaluation_slot_gets_more_takes_on_the_same_object(tmp_path, monkeypatch):
    """Evaluation splits have fixed sizes: a case still empty after the standard budget is recorded
    again (later attempt numbers) on the object already chosen; a training slot is simply left out."""
    from h2g_bench.synth.suites import EpisodeSlot, ObjectUnit

    cfg = GeneratorConfig(max_attempts_per_episode=2, eval_extra_attempts=3)
    demo = Demonstrator("D01", "adult_male", 0.19)
    ev, tr = EpisodeSlot("test", demo, "exo_topdown", True), EpisodeSlot("train", demo, "exo_topdown", False)
    unit = ObjectUnit("test-000", "necessities", 11, (ev, ev, ev, ev, ev, tr))
    # slots 0–3 succeed at once, slot 4 (evaluation) only on its 4th take, slot 5 (training) never
    good = {derive_seed(unit.seed, 0, i, 0) for i in range(4)} | {derive_seed(unit.seed, 0, 4, 3)}
    seen = []
    rec = _run_unit_keeping(unit, cfg, good, tmp_path, monkeypatch, seen)
    assert [r["episode_id"] for r in rec["rows"]] == [f"test-000-{i:02d}" for i in range(5)]
    assert [r["attempt"] for r in rec["rows"]] == [0, 0, 0, 0, 3]
    assert "object replaced" not in rec["rejected"]
    # the training slot got the standard 2 takes only; slot 4 stopped at its first success
    assert sum(s == derive_seed(unit.seed, 0, 5, a) for s in seen for a in range(5)) == 2
    assert rec["rejected"]["no reachable flip motion"] == len(seen) - 5


def test_a_replaced_object_leaves_no_episode_files_outside_the_manifest(tmp_path, monkeypatch):
    """An object that fills too few slots is replaced, and the next one rewrites the slots it fills;
    the episode files of the slots only the first one filled are removed, not left unlisted."""
    from h2g_bench.synth.suites import EpisodeSlot, ObjectUnit

    cfg = GeneratorConfig(max_attempts_per_episode=1)
    demo = Demonstrator("D01", "adult_male", 0.19)
    tr = EpisodeSlot("train", demo, "exo_topdown", False)
    unit = ObjectUnit("train-000", "necessities", 11, (tr, tr, tr))
    # the first object fills slot 0 only (replaced: 2 of 3 missing), the second slots 1 and 2
    good = {derive_seed(unit.seed, 0, 0, 0), derive_seed(unit.seed, 1, 1, 0), derive_seed(unit.seed, 1, 2, 0)}
    rec = _run_unit_keeping(unit, cfg, good, tmp_path, monkeypatch)
    assert rec["rejected"]["object replaced"] == 1
    assert [r["episode_id"] for r in rec["rows"]] == ["train-000-01", "train-000-02"]
    on_disk = sorted(p.relative_to(tmp_path).as_posix() for p in (tmp_path / "episodes").iterdir())
    assert on_disk == [r["file"] for r in rec["rows"]]


def test_an_object_sure_to_be_replaced_takes_no_more_slots_and_the_kept_episodes_are_the_same(tmp_path, monkeypatch):
    """Once more than a third of an object's slots are empty it is replaced whatever the rest give, so
    their takes are skipped (they cost a replaced object's whole CPU before). The episodes kept are the
    ones a full pass keeps: every take draws from its own seed. The last object try, which is kept
    whatever it fills, still tries every slot."""
    from h2g_bench.synth.suites import EpisodeSlot, ObjectUnit

    cfg = GeneratorConfig(max_attempts_per_episode=2)
    demo = Demonstrator("D01", "adult_male", 0.19)
    tr = EpisodeSlot("train", demo, "exo_topdown", False)
    unit = ObjectUnit("train-000", "necessities", 11, (tr,) * 6)  # replaced at 3 of 6 slots empty
    # object try 0 fills slot 5 only (its slots 0-2 fail first); try 1 fills every slot but 4
    good = {derive_seed(unit.seed, 0, 5, 0)} | {derive_seed(unit.seed, 1, s, 0) for s in (0, 1, 2, 3, 5)}
    seen: list[int] = []
    rec = _run_unit_keeping(unit, cfg, good, tmp_path, monkeypatch, seen)
    assert rec["rejected"]["object replaced"] == 1
    assert [r["episode_id"] for r in rec["rows"]] == [f"train-000-{s:02d}" for s in (0, 1, 2, 3, 5)]
    tried = {(o, s) for o in range(6) for s in range(6) for a in range(2) if derive_seed(unit.seed, o, s, a) in seen}
    assert {s for o, s in tried if o == 0} == {0, 1, 2}  # slots 3-5 of the doomed try were skipped
    assert {s for o, s in tried if o == 1} == set(range(6))  # try 1 is kept (1 of 6 empty): every slot

    # the sixth and last try is kept whatever it fills, so it tries every slot
    seen.clear()
    rec = _run_unit_keeping(unit, cfg, set(), tmp_path / "none", monkeypatch, seen)
    assert rec["rows"] == [] and rec["rejected"]["object replaced"] == 5
    tried = {(o, s) for o in range(6) for s in range(6) for a in range(2) if derive_seed(unit.seed, o, s, a) in seen}
    assert {s for o, s in tried if o == 5} == set(range(6))
    assert all({s for o, s in tried if o == k} == {0, 1, 2} for k in range(5))


def test_slots_asking_for_the_motion_that_fails_most_are_tried_first(tmp_path, monkeypatch):
    """Where slots ask for their own motion, flips are tried before in-plane rotations before transfers,
    so that a doomed object is found out before its fillable slots are paid for; the rows stay in id order."""
    from h2g_bench.synth.suites import EpisodeSlot, ObjectUnit, slot_motion

    cfg = GeneratorConfig(max_attempts_per_episode=1, slot_motion_takes=1)
    demo = Demonstrator("D01", "adult_male", 0.19)
    tr = EpisodeSlot("train", demo, "exo_topdown", False)
    unit = ObjectUnit("train-000", "necessities", 11, (tr,) * 9)
    asks = [slot_motion(unit, s, cfg) for s in range(9)]
    assert len(set(asks)) == 3  # this unit asks for all three motions, out of order
    good = {derive_seed(unit.seed, 0, s, 0) for s in range(9)}
    seen: list[int] = []
    rec = _run_unit_keeping(unit, cfg, good, tmp_path, monkeypatch, seen)
    order = [next(s for s in range(9) if derive_seed(unit.seed, 0, s, 0) == x) for x in seen]
    rank = {"flip": 0, "in_plane": 1, "transfer": 2}
    assert order == sorted(range(9), key=lambda s: rank[asks[s]]) != list(range(9))
    assert [r["episode_id"] for r in rec["rows"]] == [f"train-000-{s:02d}" for s in range(9)]


def test_grasps_fitting_a_resting_face_fit_it_at_any_yaw_and_place():
    from h2g_bench.grasping import table_feasible_grasps
    from h2g_bench.synth.generator import grasps_fitting_face

    for seed in range(20):  # the first object with several resting faces and grasps
        fam, mesh = make_object("necessities", np.random.default_rng(seed))
        obj = ObjectAsset.build("obj", "necessities", fam, mesh, seed)
        if len(obj.stable) > 1 and obj.grasps:
            break
    assert len(obj.stable) > 1
    for k in range(len(obj.stable)):
        fit = grasps_fitting_face(obj, obj.grasps, k)
        ids = {id(g) for g in fit}
        for yaw, xy in ((0.7, (0.45, 0.1)), (2.9, (0.40, -0.2))):
            here = table_feasible_grasps(obj.resting_pose(k, yaw, xy), obj.grasps)
            assert len(here) == len(fit)
        assert all(id(g) in {id(h) for h in obj.grasps} for g in fit) and len(ids) == len(fit)


def test_the_batched_table_check_gives_each_grasp_the_verdict_it_gets_alone():
    """grasps_fitting_face asks for all of an object's grasps at once (revision 4 bytes depend on it)."""
    from h2g_bench.geometry import make_pose, quat_to_matrix
    from h2g_bench.grasping import Grasp, table_feasible_grasps, table_feasible_mask

    rng = np.random.default_rng(4)
    grasps = [Grasp(make_pose(quat_to_matrix(rng.normal(size=4)), rng.normal(scale=0.05, size=3)),
                    float(rng.uniform(0.0, 0.08)), np.zeros((2, 3)), np.zeros((2, 3)), 1.0) for _ in range(3000)]
    for z in (0.74, 0.76, 0.80):  # objects resting at, just above and well above the table top
        O = make_pose(quat_to_matrix(rng.normal(size=4)), [0.45, 0.0, z])
        alone = [bool(table_feasible_grasps(O, [g])) for g in grasps]
        mask = table_feasible_mask(O, grasps)
        assert mask.tolist() == alone and 0 < sum(alone) < len(alone)
    assert table_feasible_mask(O, []).shape == (0,)


def _toy_asset():
    fam, mesh = make_object("toys", np.random.default_rng(3))
    return ObjectAsset.build("obj", "toys", fam, mesh, 1)


def test_sdf_gradient_is_the_derivative_of_the_interpolated_distance():
    obj = _toy_asset()
    P = obj.points[:300] + np.random.default_rng(1).normal(size=(300, 3)) * 0.004
    h = 1e-7
    numeric = np.stack([(obj.sdf(P + h * e) - obj.sdf(P - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    assert np.abs(obj.sdf.gradient(P) - numeric).max() < 0.01
    assert np.median(np.linalg.norm(obj.sdf.gradient(P), axis=1)) == pytest.approx(1.0, abs=0.1)


def test_a_shared_sdf_is_built_once_per_mesh_equals_a_fresh_one_and_cannot_be_edited():
    import trimesh

    from h2g_bench.sdf import GridSDF, shared_sdf

    box, ball = trimesh.creation.box((0.05, 0.04, 0.03)), trimesh.creation.icosphere(2, 0.03)
    a = shared_sdf(box)
    assert shared_sdf(box.copy()) is a and shared_sdf(ball) is not a  # keyed by content, not identity
    np.testing.assert_array_equal(a.values, GridSDF(box).values)
    with pytest.raises(ValueError, match="read-only"):
        a.values[0, 0, 0] = 1.0


@pytest.mark.parametrize("grasp_type", ["pinch", "power", "tripod", "lateral"])
def test_hand_fit_closed_form_jacobian_matches_central_differences(grasp_type):
    """Revision 3's hand fit: wrist terms in closed form, finger closures by one-finger FK."""
    from h2g_bench.synth.grasp_synthesis import hand_fit
    from h2g_bench.synth.hand import HandModel

    obj = _toy_asset()
    fit = hand_fit(HandModel(0.18), obj.grasps[0], grasp_type, obj.sdf, np.random.default_rng(0))
    for k in range(3):
        x = fit.x0 + np.random.default_rng(k).normal(size=fit.x0.shape) * 0.05
        A = fit.jac(x)
        h = 1e-7
        N = np.stack([(fit.residuals(x + h * e) - fit.residuals(x - h * e)) / (2 * h) for e in np.eye(len(x))], 1)
        err = np.abs(A - N)
        # a handful of points may sit on an SDF cell boundary or the penetration threshold (kinks)
        assert np.mean(err.max(axis=1) > 0.02 * np.abs(N).max()) < 0.02
        assert np.median(err) < 1e-4
        assert np.abs(A[:6] - N[:6]).max() < 0.01  # the fingertip targets: smooth everywhere


def test_both_hand_fit_jacobians_place_the_hand_on_the_grasp():
    from h2g_bench.synth.grasp_synthesis import fit_hand
    from h2g_bench.synth.hand import HandModel

    obj = _toy_asset()
    hand = HandModel(0.18)
    placed = {}
    for jac, nfev in (("numeric", 25), ("analytic", 40)):
        placed[jac] = [fit_hand(hand, g, "pinch", obj.sdf, np.random.default_rng(i), object_points=obj.points,
                                jacobian=jac, max_nfev=nfev)[0] for i, g in enumerate(obj.grasps[:12])]
    n = {k: sum(p is not None for p in v) for k, v in placed.items()}
    assert n["analytic"] >= max(1, n["numeric"] - 2)
    with pytest.raises(ValueError, match="jacobian"):
        fit_hand(hand, obj.grasps[0], "pinch", obj.sdf, np.random.default_rng(0), jacobian="exact")


def test_generator_revisions_are_presets_with_their_own_cache_folder():
    from h2g_bench.synth.suites import GENERATOR_REVISION, REVISIONS, ensure_suite, generator_config, suite_root

    assert REVISIONS[2] == GeneratorConfig()  # revision 2 = the defaults (the shipped data)
    assert REVISIONS[3].flip_aware_grasps and REVISIONS[3].hand_fit_jacobian == "analytic"
    # flip_face="fitting" was measured against revision 3 and not adopted; revision 4 took the slot's
    # own motion for 4 takes and the as-run validation replay; revision 5 for all 6 standard takes
    assert all(c.flip_face == "random" for c in REVISIONS.values())
    assert [c.slot_motion_takes for c in REVISIONS.values()] == [0, 0, 4, 6]
    assert [c.validation_replay for c in REVISIONS.values()] == ["seed0", "seed0", "as_run", "as_run"]
    assert generator_config() == REVISIONS[GENERATOR_REVISION]
    assert suite_root("mini", 0, 3).name == "h2g-synth-mini-v1-g3-seed0"
    assert suite_root("mini", 0, 4).name == "h2g-synth-mini-v1-g4-seed0"  # listed: its preset is final
    assert suite_root("mini", 0, 5).name == "h2g-synth-mini-v1-g5-seed0"
    assert suite_root("mini", 0, 2) != suite_root("mini", 0, 3)
    with pytest.raises(ValueError, match="unknown generator revision 9"):
        ensure_suite("smoke", revision=9)


def test_a_draft_revision_is_opt_in_and_its_cache_folder_names_its_preset(monkeypatch):
    from h2g_bench.synth import suites

    draft = replace(suites.REVISIONS[5], min_displacement=0.15, displacement_range=(0.2, 0.3))
    monkeypatch.setattr(suites, "DRAFT_REVISIONS", {6: draft})
    assert suites.GENERATOR_REVISION not in suites.DRAFT_REVISIONS
    assert suites.generator_config(6) == draft
    name = suites.suite_root("mini", 0, 6).name
    assert name.startswith("h2g-synth-mini-v1-g6-draft-") and name.endswith("-seed0")
    monkeypatch.setattr(suites, "DRAFT_REVISIONS", {6: replace(draft, min_displacement=0.16)})
    assert suites.suite_root("mini", 0, 6).name != name  # an edited draft never reuses a stale cache
    assert suites.suite_root("mini", 0, 5).name == "h2g-synth-mini-v1-g5-seed0"  # a listed one: no preset hash


def test_draft_6_searches_with_one_ik_restart_and_keeps_revision_5s_evaluation_splits(monkeypatch, tmp_path):
    """Draft 6 (issue 19 item 5) is revision 5 with one random IK restart, not four, in the generator's reach
    checks, their stalled solves stopped after 5 iterations, not 10, the tracker's noise drawn frame by
    frame and holds on grasps backed off over 20 mm from the table tried last, and nothing else; it keeps
    revision 5's evaluation splits (its pack, and revision 5's preset where they are generated here), so the two revisions'
    results score the same test episodes."""
    from h2g_bench.sim.kinematics import ArmKinematics
    from h2g_bench.synth import generator, suites

    r5, r6 = suites.REVISIONS[5], suites.DRAFT_REVISIONS[6]
    assert {k for k, v in r6.to_json().items() if r5.to_json()[k] != v} == {
        "reach_restarts", "ik_stall_iters", "tracker_draws", "hold_max_backoff", "hold_far_backoff"}
    assert (r5.reach_restarts, r6.reach_restarts, r5.ik_stall_iters, r6.ik_stall_iters) == (4, 1, 10, 5)
    assert (r5.tracker_draws, r6.tracker_draws) == ("per_track", "per_frame")
    assert (r5.hold_max_backoff, r6.hold_max_backoff, r6.hold_far_backoff) == (None, 0.02, "last")
    # the setting reaches the solver: an unreachable pose costs the home attempt plus `restarts` more
    solves, dls = [], ArmKinematics._dls
    monkeypatch.setattr(ArmKinematics, "_dls", lambda self, *a, **k: solves.append(1) or dls(self, *a, **k))
    far = np.eye(4)
    far[:3, 3] = [1.5, 0.3, 0.9]
    for restarts, attempts in ((4, 5), (1, 2)):
        solves.clear()
        cfg = replace(GeneratorConfig(), ik_stall_iters=10, reach_restarts=restarts)
        assert not generator._reachable("left", [far], np.random.default_rng(0), cfg)
        assert len(solves) == attempts
    # evaluation: revision 5's pack by name, revision 5's preset for every evaluation-only unit
    assert suites.pack_name("mini", 0, 6) == suites.pack_name("mini", 0, 5) == "mini-g5-seed0"
    assert suites.suite_root("mini", 0, 6) != suites.suite_root("mini", 0, 5)  # its own cache folder
    seen = {}

    def record(args):
        unit, _root, cfg_d = args
        seen[unit.object_id] = cfg_d["reach_restarts"]
        return {"object_id": unit.object_id, "rows": [], "rejected": {}, "slots": len(unit.slots), "seconds": 0.0}

    monkeypatch.setattr(suites, "_run_unit", record)
    ds = suites.build_dataset(tmp_path / "d", "smoke", progress=False, revision=6, eval_from_pack=False)
    assert seen == {"test-000": 4, "test-001": 4, "test-002": 4, "train-0000": 1, "train-0001": 1, "train-0002": 1,
                    "val-0000": 1}
    meta = json.loads((ds / "dataset.json").read_text())
    assert meta["generator"]["revision"] == 6 and meta["evaluation_generator"]["revision"] == 5
    assert meta["evaluation_generator"]["config"] == json.loads(json.dumps(r5.to_json()))


def test_revision_4_targets_lie_at_least_twice_the_success_radius_away_inside_the_workspace():
    from h2g_bench.metrics import SR_FRACTION, TABLE_WIDTH
    from h2g_bench.synth.generator import _target_in_workspace
    from h2g_bench.synth.suites import REVISIONS

    cfg = REVISIONS[4]
    assert cfg.min_displacement >= 2 * SR_FRACTION * TABLE_WIDTH
    rng = np.random.default_rng(0)
    kept = 0
    for _ in range(300):
        xy1 = (rng.uniform(*cfg.workspace_x), rng.uniform(*cfg.workspace_y))
        dist = rng.uniform(*cfg.displacement_range)
        try:
            x, y = _target_in_workspace(xy1, dist, rng.uniform(0, 2 * np.pi), rng, cfg)
        except Rejected:
            continue
        kept += 1
        assert cfg.workspace_x[0] <= x <= cfg.workspace_x[1] and cfg.workspace_y[0] <= y <= cfg.workspace_y[1]
        assert np.hypot(x - xy1[0], y - xy1[1]) == pytest.approx(dist)  # never clipped
    assert kept > 250
    with pytest.raises(Rejected, match="inside the workspace"):
        _target_in_workspace((0.3, 0.0), 5.0, 0.0, rng, cfg)
    with pytest.raises(ValueError, match="min_displacement"):
        GeneratorConfig(min_displacement=0.14, displacement_range=(0.08, 0.24))


@pytest.mark.slow
def test_revision_3_still_rebuilds_the_committed_evaluation_cases_byte_for_byte(tmp_path):
    """mini's evaluation object test-009 regenerated on revision 3 equals the committed fixture (the
    episodes the committed rows score), so a generator change that moves a draw of a listed revision fails."""
    import csv
    from pathlib import Path

    from h2g_bench.synth.suites import REVISIONS, plan_units, run_units

    fixture = Path(__file__).parent / "fixtures" / "mini-sample" / "manifest.csv"
    with fixture.open() as f:
        want = {r["episode_id"]: r["sha256"] for r in csv.DictReader(f) if r["object_id"] == "test-009"}
    unit = next(u for u in plan_units(SUITES["mini"], 0) if u.object_id == "test-009")
    (record,) = run_units([unit], tmp_path, REVISIONS[3])
    from platform_goldens import expect_exact

    def same_episodes(got: dict, committed: dict) -> None:
        assert sorted(got) == sorted(committed)

    expect_exact("mini-rev3-test-009", {r["episode_id"]: r["sha256"] for r in record["rows"]}, want, fixture,
                 weak=same_episodes)


# ----------------------------------------------------------------------------- options measured for a next revision
SLOT_MOTION = GeneratorConfig(slot_motion_takes=3)  # experiments' settings; no listed revision uses them
AS_RUN = GeneratorConfig(validation_replay="as_run")


def test_slot_motions_follow_the_mix_and_exist_only_where_asked_for():
    from collections import Counter

    from h2g_bench.synth.suites import REVISIONS, slot_motion

    units = plan_units(SUITES["mini"])
    assert all(slot_motion(u, i, REVISIONS[r]) is None for r in (2, 3) for u in units[:5]
               for i in range(len(u.slots)))
    kinds = [slot_motion(u, i, SLOT_MOTION) for u in units for i in range(len(u.slots))]
    assert kinds == [slot_motion(u, i, SLOT_MOTION) for u in units for i in range(len(u.slots))]  # seeded
    assert all(slot_motion(u, i, SLOT_MOTION, attempt=3) is None for u in units[:5] for i in range(len(u.slots)))
    share = {k: n / len(kinds) for k, n in Counter(kinds).items()}
    for k, p in SLOT_MOTION.motion_mix.items():  # 435 slots: 4 binomial standard deviations
        assert abs(share[k] - p) < 4 * np.sqrt(p * (1 - p) / len(kinds)), (k, share)


def test_an_evaluation_case_asks_for_its_own_motion_in_every_take_on_revision_4():
    """Revision 4: a training slot asks for its motion in its first 4 takes, an evaluation case in all
    60 (standard and top-up), so a flip case is not filled by whatever motion a later take draws."""
    from h2g_bench.synth.suites import REVISIONS, slot_motion

    cfg = REVISIONS[4]
    unit = plan_units(SUITES["mini"])[0]
    first = slot_motion(unit, 0, cfg, 0, True)
    assert first is not None
    assert slot_motion(unit, 0, cfg, cfg.slot_motion_takes, True) is None  # a training slot draws
    assert all(slot_motion(unit, 0, cfg, a, True, evaluation=True) == first for a in range(60))
    assert slot_motion(unit, 0, cfg, 60, True, evaluation=True) is None


@pytest.mark.parametrize("setting", ["revision 3", "as run", "slot motion"])
def test_takes_ask_for_the_slots_motion_and_validate_as_configured(tmp_path, monkeypatch, setting):
    """With ``slot_motion_takes`` a failed flip take is taken again as a flip (the first 3 takes), not
    redrawn as any motion at once; the validation replays as a default oracle run will ("as_run")
    or with executor seed 0 (revisions 2 and 3)."""
    import h2g_bench.synth.suites as suites
    from h2g_bench.synth.suites import REVISIONS, EpisodeSlot, ObjectUnit, _run_unit, slot_motion

    template = _one_episode(3)
    cfg = {"revision 3": REVISIONS[3], "as run": AS_RUN, "slot motion": SLOT_MOTION}[setting]
    demo = Demonstrator("D01", "adult_male", 0.19)
    unit = ObjectUnit("test-000", "necessities", 11, tuple(EpisodeSlot("test", demo, "exo_topdown", True)
                                                          for _ in range(6)))
    asked: dict[str, list] = {}
    replayed: list[bool] = []
    envs: list = []

    def fake_generate(asset, demonstrator, viewpoint, ep_id, seed, cfg_, kind=None):
        asked.setdefault(ep_id, []).append(kind)
        if len(asked[ep_id]) < 5:  # four rejected takes, then one kept
            raise Rejected("no reachable flip motion")
        return template

    def fake_replay(ep, mesh, as_run=True, env=None):
        replayed.append(as_run)
        envs.append(env)
        return {"valid": True, "success": True}

    monkeypatch.setattr(suites, "generate_episode", fake_generate)
    monkeypatch.setattr(suites, "oracle_replay", fake_replay)
    rec = _run_unit((unit, str(tmp_path), cfg.to_json()))
    assert len(rec["rows"]) == 6
    for s_idx in range(6):
        ep_id = f"test-000-{s_idx:02d}"
        kind = slot_motion(unit, s_idx, cfg)
        # the first 3 takes ask for the slot's motion, later ones draw their own (None)
        assert asked[ep_id] == ([kind] * 3 + [None] * 2 if setting == "slot motion" else [None] * 5)
        assert (kind in cfg.motion_mix) if setting == "slot motion" else kind is None
    # as_run: replayed as `h2g-bench run --method oracle` will (test_runner checks that it is)
    assert replayed == [setting == "as run"] * 6
    # one env for the unit's replays, so that they share its compiled scene (test_runner checks the
    # records equal fresh envs')
    assert envs[0] is not None and all(e is envs[0] for e in envs)


def test_a_fitting_flip_lands_only_on_a_face_that_a_start_grasp_fits():
    from h2g_bench.synth.generator import flip_face, grasps_fitting_face

    fam, mesh = make_object("toys", np.random.default_rng(0))
    obj = ObjectAsset.build("obj", "toys", fam, mesh, 0)
    assert len(obj.stable) >= 3
    # the start grasps that do not fit face 1: a flip from face 0 must land elsewhere
    unfit1 = {id(g) for g in obj.grasps} - {id(g) for g in grasps_fitting_face(obj, obj.grasps, 1)}
    start = [g for g in obj.grasps if id(g) in unfit1]
    fits = {k: grasps_fitting_face(obj, start, k) for k in range(1, len(obj.stable))}
    assert start and not fits[1] and any(fits.values())
    landed = set()
    for i in range(30):
        k2, grasps = flip_face(obj, start, 0, np.random.default_rng(i), "fitting")
        assert k2 != 0 and fits[k2] and [id(g) for g in grasps] == [id(g) for g in fits[k2]]
        landed.add(k2)
    assert landed <= {k for k, f in fits.items() if f}
    rejected = 0  # the "random" rule of revisions 2 and 3 draws face 1 too, and rejects the take
    for i in range(30):
        try:
            flip_face(obj, start, 0, np.random.default_rng(i), "random")
        except Rejected:
            rejected += 1
    assert 0 < rejected < 30
    with pytest.raises(Rejected, match="both the start and the flipped pose"):
        flip_face(obj, [], 0, np.random.default_rng(0), "fitting")
    with pytest.raises(ValueError, match="flip_face"):
        GeneratorConfig(flip_face="any")


def test_a_placement_pairs_the_hand_and_the_umi_only_within_the_imitation_bound():
    """place_demonstration_grasp is the planner's placement step; the funnel benchmark reads its reasons."""
    import dataclasses

    from h2g_bench.synth.generator import place_demonstration_grasp
    from h2g_bench.synth.hand import HandModel
    from h2g_bench.synth.suites import REVISIONS

    obj = _toy_asset()
    hand = HandModel(0.18)
    O1 = obj.resting_pose(0, 0.0, (0.45, 0.0))
    mass = float(obj.mesh.volume * 1000.0)
    loose, strict = (dataclasses.replace(REVISIONS[3], max_centre_offset=b) for b in (1.0, 0.0))
    seen = set()
    for i, g in enumerate(obj.grasps[:12]):
        a = place_demonstration_grasp(obj, hand, g, O1, mass, np.random.default_rng(i), loose)
        b = place_demonstration_grasp(obj, hand, g, O1, mass, np.random.default_rng(i), strict)
        seen.add(a.failure)
        assert a.failure in ("", "no contact") or a.failure.startswith("hand fit: ")
        assert b.failure == a.failure or (a.ok and b.failure == "centre offset")
        if a.ok:  # same draws, same fit: only the bound differs
            assert b.failure == "centre offset" and not b.ok
            assert np.allclose(a.grasp.T_obj_tcp, b.grasp.T_obj_tcp)
            # the offset is the contact centre seen from the UMI grasp's frame
            T = a.grasp.T_obj_tcp
            assert np.allclose(T[:3, :3] @ a.offset + T[:3, 3], a.contact_obj)
    assert "" in seen  # at least one of the 12 grasps pairs under the loose bound


def test_an_imitating_grasp_lies_within_the_offset_and_turn_of_the_fitted_one_and_is_usable_at_the_start():
    from h2g_bench.geometry import FLIP_Z, geodesic_angle
    from h2g_bench.grasping import table_feasible_grasps
    from h2g_bench.synth.generator import imitating_grasp

    obj = _toy_asset()
    O1 = obj.resting_pose(0, 0.4, (0.40, 0.10))
    usable = table_feasible_grasps(O1, obj.grasps)
    fitted = usable[0]
    # a hand centre 6 mm off the fitted grasp's TCP, across its jaws: the kind of take revision 3 rejects
    centre = fitted.T_obj_tcp[:3, 3] + 0.006 * fitted.T_obj_tcp[:3, 1]
    found = 0
    for max_deg in (10.0, 20.0, 45.0):
        g = imitating_grasp(obj, O1, centre, fitted, 0.008, max_deg)
        if g is None:
            continue
        found += 1
        assert np.linalg.norm(g.T_obj_tcp[:3, 3] - centre) <= 0.008
        R = fitted.T_obj_tcp[:3, :3]
        turn = min(geodesic_angle(g.T_obj_tcp[:3, :3], R), geodesic_angle(g.T_obj_tcp[:3, :3], R @ FLIP_Z))
        assert np.degrees(turn) <= max_deg + 1e-9
        assert any(np.array_equal(g.T_obj_tcp, u.T_obj_tcp) for u in usable)  # a grasp usable at the start
    assert found  # the fitted grasp itself (6 mm away, 0° turn) qualifies at the least
    # the nearest of those within both bounds (checked one by one), and none where none is that near
    R = fitted.T_obj_tcp[:3, :3]

    def within(u, max_deg):
        turn = min(geodesic_angle(u.T_obj_tcp[:3, :3], R), geodesic_angle(u.T_obj_tcp[:3, :3], R @ FLIP_Z))
        return np.degrees(turn) <= max_deg and np.linalg.norm(u.T_obj_tcp[:3, 3] - centre) <= 0.008

    best = min((u for u in usable if within(u, 45.0)), key=lambda u: np.linalg.norm(u.T_obj_tcp[:3, 3] - centre))
    np.testing.assert_array_equal(imitating_grasp(obj, O1, centre, fitted, 0.008, 45.0).T_obj_tcp, best.T_obj_tcp)
    assert imitating_grasp(obj, O1, centre + 0.5, fitted, 0.008, 45.0) is None
    with pytest.raises(ValueError, match="imitation_regrasp_deg"):
        GeneratorConfig(imitation_regrasp_deg=-1.0)


@pytest.mark.slow
@pytest.mark.parametrize("revision", [4, 5])
def test_a_listed_revision_regenerates_its_committed_mini_evaluation_cases(tmp_path, revision):
    """mini's evaluation object test-003 (its quickest: ~70 s on revision 4, ~12 s on 5) regenerated on
    each revision with a committed pack equals the pack's episodes, bit for bit on the platform the pack
    was made on (its dataset.json says which); elsewhere the same episode ids (tests/platform_goldens.py).
    So a generator change that moves a draw of a listed revision fails here."""
    import json

    from platform_goldens import expect_exact

    from h2g_bench.data.io import Dataset
    from h2g_bench.synth.eval_packs import committed_pack
    from h2g_bench.synth.suites import REVISIONS, pack_name, plan_units, run_units

    root = committed_pack(pack_name("mini", 0, revision))
    assert root is not None
    pack = Dataset(root)
    want = {e: r["sha256"] for e, r in pack.rows.items() if r["object_id"] == "test-003"}
    assert len(want) == 8
    unit = next(u for u in plan_units(SUITES["mini"], 0) if u.object_id == "test-003")
    (record,) = run_units([unit], tmp_path, REVISIONS[revision])

    def same_episodes(got: dict, committed: dict) -> None:
        assert sorted(got) == sorted(committed)

    made_on = json.loads((root / "dataset.json").read_text()).get("numeric_platform")
    expect_exact(f"mini-rev{revision}-test-003", {r["episode_id"]: r["sha256"] for r in record["rows"]}, want,
                 root / "manifest.csv", weak=same_episodes, committed_platform=made_on)


def test_revision_5_places_every_hold_and_keeps_what_revision_4_keeps_an_episode_to(monkeypatch):
    """Revision 5 (issue 19 item 5) is revision 4 with a cheaper candidate search and two settings
    re-calibrated to keep revision 4's pair similarity and training flip share, and nothing else: no hand
    is fitted (a fit took 68 % of revision 4's generation time), and each kept episode still passes the
    schema and the pair filter, reproducibly."""
    import h2g_bench.synth.generator as generator
    from h2g_bench.synth.suites import REVISIONS

    r4, r5 = REVISIONS[4], REVISIONS[5]
    changed = {k for k, v in r5.to_json().items() if r4.to_json()[k] != v}
    assert changed == {"start_grasps", "hold_reach_screen", "ik_stall_iters", "max_centre_offset", "slot_motion_takes"}
    assert (r4.start_grasps, r4.hold_reach_screen, r4.ik_stall_iters) == ("fit", False, 0)
    # every standard take of a training slot asks for the slot's motion (no more takes exist)
    assert r5.slot_motion_takes == r5.max_attempts_per_episode and r5.max_centre_offset < r4.max_centre_offset

    def no_fit(*a, **k):
        raise AssertionError("revision 5 fits no hand")

    monkeypatch.setattr(generator, "fit_hand", no_fit)
    rng = np.random.default_rng(7)
    fam, mesh = make_object("necessities", rng)
    obj = ObjectAsset.build("obj", "necessities", fam, mesh, 7)
    demo = Demonstrator("D01", "adult_male", 0.19)
    kept = {}
    for kind in ("transfer", "in_plane"):
        for attempt in range(12):
            seed = derive_seed(3, kind, attempt)
            try:
                kept[kind] = (seed, generate_episode(obj, demo, "exo_topdown", "e", seed, r5, kind))
                break
            except Rejected:
                continue
    assert set(kept) == {"transfer", "in_plane"}
    for kind, (seed, ep) in kept.items():
        validate_episode(ep)
        assert ep.attrs["pair_similarity"] >= r5.similarity_threshold
        again = generate_episode(obj, demo, "exo_topdown", "e", seed, r5, kind)
        assert npz_bytes(episode_to_arrays(again)) == npz_bytes(episode_to_arrays(ep))
