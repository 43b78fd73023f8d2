"""Suites (``mini``, ``full``), their splits, and the parallel, resumable dataset build.

Splits are by object, so no test object appears in training (the paper's protocol):

- ``test``: 186 cases over 40 unseen objects (the paper's size), default demonstrators and viewpoint.
- ``hand-scale``: 36 cases on the test objects by 10 unseen demonstrators — 4 adult males,
  4 adult females (3 cases each) and 2 children (6 each) — the paper's Table 7 groups.
- ``viewpoint``: 20 cases on the test objects seen from each of the four viewpoints (Table 8).
- ``train`` / ``val``: the remaining objects.

``mini`` and ``full`` share the test objects and the three evaluation splits exactly (both derive
them from the same seeds), so results on ``mini`` have the paper's sample sizes; ``mini`` only
shrinks the training data, and ``full`` is served by ``mini``'s eval pack (``SHARED_EVALUATION``).
Every evaluation episode passed the oracle replay on the simulated robot (that is the definition of
the splits); training episodes that fail it are kept but flagged.
The evaluation splits have fixed sizes: a case still empty after the standard budget of takes is
recorded again on its object (``GeneratorConfig.eval_extra_attempts``) until one take passes.

Work is split into one unit per object; a unit writes its mesh, its episodes and a small
``units/<object_id>.json`` record atomically, so an interrupted build resumes where it stopped and
the result does not depend on the number of worker processes.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from h2g_bench.cache import cache_dir
from h2g_bench.data.io import (
    atomic_write_bytes,
    atomic_write_json,
    dataset_hash,
    save_episode,
    write_manifest,
)
from h2g_bench.data.meshes import load_mesh, obj_bytes
from h2g_bench.data.schema import FORMAT_VERSION, VIEWPOINTS, DatasetError
from h2g_bench.numeric_platform import numeric_platform
from h2g_bench.process_pool import single_threaded
from h2g_bench.synth.eval_packs import EVAL_SPLITS, committed_pack, compare_with_pack, packs_dir
from h2g_bench.synth.generator import (
    Demonstrator,
    GeneratorConfig,
    ObjectAsset,
    Rejected,
    capable_mix,
    derive_seed,
    draw_motion,
    generate_episode,
)
from h2g_bench.synth.objects import CATEGORY_SHARES, category_counts, make_object

# A generator revision is a named GeneratorConfig preset. A dataset records the revision it was built
# with (cache folder name, dataset.json), so a cache of one revision is never taken for another, and
# every listed revision still rebuilds byte for byte, so results measured on it stay reproducible.
# 2: empty evaluation slots get further takes on their object (the splits hold 186 / 36 / 80).
# 3: flips choose the target face first (flip_aware_grasps), twice the end poses are tried for reach,
#    the hand fit uses its closed-form Jacobian and more iterations, and the UMI operator imitates the
#    hand more closely: centres within 8 mm, smaller path deviations — the calibration that brings the
#    retained pairs to the paper's similarity (benchmarks/generator_revisions.py, 12 objects of `full`:
#    mean 0.957 / median 0.958; revision 2: 0.940 / 0.941). The default: every shipped checkpoint
#    and committed row was rebuilt on it (tools/rebuild_results.py); the default moves only that way.
# 4: tasks a no-op cannot pass. Every target lies 15–30 cm from the start, unclipped, inside
#    the part of the table the arms reach (benchmarks/arm_reach.py: top-down grasps 4 cm above the
#    table at ≥ 2 of 4 wrist yaws, with pre-grasp, reach x 0.15–0.55 m across the table's width,
#    with a gap at x ≥ 0.43 m between the arms; revision 3 used x 0.36–0.54, y ±0.26), so the
#    success radius (0.07 m) is at most half of any displacement; the validation replays each take as
#    a default `run --method oracle` will. The Demo's object poses are a pose tracker's reports (the
#    truth under truth/*); 256 tracks carry the depth camera's readings, stored as float16, and the
#    observed hand is stored as int8 offsets from its joints (data.hand_codec). Flips: the target
#    face first, among those some start grasp still fits, the hand placed directly on such a grasp
#    and re-aimed onto its region (flip_grasps="placed", 12 grasps per start pose); a flip tips the
#    object at least 45°; a slot's first 4 takes ask for its own motion, and the objects that can be
#    flipped (ObjectAsset.can_flip: 26 of mini's 40 evaluation objects, 197 of its 302 cases) are asked
#    for 60 % flips, those that cannot for none, so that the suite asks motion_mix's 40 %
#    (docs/data.md: flips 4.8 % → 30.1 % of mini's test split, 30–36 % of every split). The operator
#    imitates the hand's contact centre within 7 mm (revision 3: 8): with observed poses and 40 % flips,
#    8 mm left the retained pairs at 0.9543 / 0.9575 (24 training objects), 7 mm brings them to the
#    paper's 0.957 / 0.958 (0.9576 / 0.9588) with every slot filled; 6 mm overshoots (docs/data.md).
#    An evaluation case asks for its own motion in every take (eval_slot_motion_takes=60: the 6
#    standard takes and the 54 top-up ones): with 4 such takes, as training slots have, mini kept
#    26.3 % flips in test and 25.0 % in hand-scale, below the 30 % asked (issue 19); on 4 flippable
#    evaluation objects every take kept 14 flips of 32 cases instead of 10 at +18 % CPU. Built so,
#    mini's evaluation splits have 42.5 / 40.0 / 47.4 % flips (test / hand-scale / viewpoint), and 10 of
#    the 302 cases stay empty (test-001 kept 1 of 8 after 5 replacements, test-024 5 of 8): a case whose
#    object cannot perform its motion is left empty rather than filled with another motion, so the
#    fixed split sizes hold on revision 3 only (the pack's counts: 179 / 35 / 78).
#    Measured on revision 3 (the 8 evaluation objects test-000…007, 64 cases,
#    benchmarks/generator_revisions.py --split test --first 0 --objects 8): flip_face="fitting" and
#    validation_replay="as_run" kept 63 cases (one left empty: the fixed split sizes fail), 3.2 %
#    flips against revision 3's 6.2 %, and replaced 12 objects against 5; so flip_face stays "random".
_REVISION_3 = GeneratorConfig(flip_aware_grasps=True, end_pose_candidates=12, hand_fit_jacobian="analytic",
                              hand_fit_max_nfev=40, max_centre_offset=0.008, umi_sigma_pos=0.0015,
                              umi_sigma_rot_deg=2.5, eval_extra_attempts=54)  # the tighter imitation needs more takes
REVISIONS: dict[int, GeneratorConfig] = {
    2: GeneratorConfig(),
    3: _REVISION_3,
    4: replace(_REVISION_3, workspace_x=(0.24, 0.52), workspace_y=(-0.50, 0.50), displacement_range=(0.15, 0.30),
               min_displacement=0.14, validation_replay="as_run", object_pose_observation="tracked",
               track_points=256, track_depth=True, compact_tracks=True, compact_hand=True,
               flip_grasps="placed", flip_grasp_tries=12, slot_motion_takes=4, flip_capable_share=0.6,
               flip_min_tilt_deg=45.0, max_centre_offset=0.007, eval_slot_motion_takes=60),
}
# Revision 5 (issue 19 item 5, generation throughput): revision 4's episodes from a cheaper search.
# Every hold is placed, not fitted (start_grasps), only on grasps an arm reaches (hold_reach_screen), and
# the reach checks stop stalled IK solves (ik_stall_iters). Two settings are re-calibrated to keep what
# revision 4 has, measured on the whole of `mini` (docs/data.md, "Revision 5"): the centre bound 6.5 mm
# (at 7 mm pair similarity fell to 0.9548 / 0.9546; the paper has 0.957 / 0.958) and every standard take
# of a training slot asking for its motion (slot_motion_takes=6: at 4, 29.3 % of training episodes were
# flips, under issue 19's 30 %). Listed 2026-12-21; the default since its rebuild (every checkpoint and row).
REVISIONS[5] = replace(REVISIONS[4], start_grasps="placed", hold_reach_screen=True, ik_stall_iters=10,
                       max_centre_offset=0.0065, slot_motion_takes=6)
# Draft revisions: under construction, opt-in with --data-revision, never the default. A draft's
# preset may still change, so its cache folder carries a hash of the preset (a stale draft cache is
# never reused) and no result on a draft is comparable across commits. Revisions 4 and 5 were drafts
# until their presets were final (2026-12-18, 2026-12-21).
# Draft 6 (issue 19 item 5): revision 5's episodes from a cheaper reach search. The generator's reach
# checks take one random IK restart, not four (GeneratorConfig.reach_restarts), and end a solve that has
# stalled for 5 iterations, not 10 (ik_stall_iters); the executor, and so the oracle replay, takes neither.
# On mini's 42 training and validation objects each kept the same episodes per slot, flips and similarity,
# and each cut the CPU by a tenth; together 2.71x revision 3's kept episodes per CPU second on mini (revision 5:
# 2.30x) and 2.94x on full's training objects 200-241 (2.29x), interleaved (docs/data.md, "Draft revision 6").
# It also draws the point tracker's noise frame by frame (tracker_draws="per_frame": the same tracker, other
# bytes); with that and the executor's cheaper arm choice (every revision), 2.81x on mini (revision 5: 2.37x)
# and 3.00x on full 200-241 (2.27x).
# It also tries a placed hold on a grasp the table backed off by over 20 mm only after every other grasp
# (hold_max_backoff, hold_far_backoff="last"): the hand aims at the backed-off TCP, off the object, and such
# holds cost 0.7-1.6 CPU s per usable hold against 0.2-0.3 s below 20 mm; +8.5 % kept per CPU s, the same
# episodes per slot, flips and similarity. With the grasp sampler's shared speed-up: 2.97x revision 3 on mini
# (revision 5: 2.43x) and 3.30x on full 200-241 (2.27x) (docs/data.md, "Draft revision 6: holds on backed-off
# grasps last").
DRAFT_REVISIONS: dict[int, GeneratorConfig] = {6: replace(REVISIONS[5], reach_restarts=1, ik_stall_iters=5,
                                                          tracker_draws="per_frame", hold_max_backoff=0.02,
                                                          hold_far_backoff="last")}
# A revision that changes only how training episodes are searched keeps an earlier revision's evaluation
# splits, case for case: its evaluation units are that revision's (its committed eval pack, or generated
# with its preset by --regenerate-eval), so results on the two revisions score the same test episodes and
# differ only by what the methods were trained on, and no second pack of the same cases is committed.
EVALUATION_REVISION: dict[int, int] = {6: 5}
GENERATOR_REVISION = 5  # the default revision: the one the shipped checkpoints and committed rows used
DEFAULT_VIEWPOINT = "exo_topdown"  # the fixed recording camera of the paper's setup (above the table)
DEFAULT_SEED = 0
TEST_OBJECTS = 40
TEST_CASES = 186
ORACLE_MAX_TOPA_DEG = 20.0  # an evaluation episode must be placeable by the oracle this accurately


@dataclass(frozen=True)
class SuiteSpec:
    name: str
    train_objects: int
    val_objects: int
    episodes_per_object: tuple[int, int]  # train/val episodes per object (inclusive range)
    test_objects: int = TEST_OBJECTS
    test_cases: int = TEST_CASES
    hand_scale_cases: tuple[int, int] = (3, 6)  # per adult / per child demonstrator
    viewpoint_cases: int = 20  # per viewpoint


SUITES = {
    "mini": SuiteSpec("mini", train_objects=36, val_objects=6, episodes_per_object=(3, 4)),
    "full": SuiteSpec("full", train_objects=1254 - TEST_OBJECTS - 60, val_objects=60, episodes_per_object=(3, 5)),
    # a few minutes on one core; for tests and quick trials only (its eval splits are not the paper's)
    "smoke": SuiteSpec("smoke", train_objects=3, val_objects=1, episodes_per_object=(2, 2), test_objects=3,
                       test_cases=5, hand_scale_cases=(0, 1), viewpoint_cases=1),
}


def _demonstrators(seed: int) -> tuple[list[Demonstrator], list[Demonstrator]]:
    """(pool for train/test, unseen hand-scale demonstrators). Hand lengths: ANSUR II / Snyder 1977."""
    rng = np.random.default_rng(derive_seed(seed, "demonstrators"))
    pool = []
    for i in range(12):
        male = i % 2 == 0
        length = rng.normal(0.1933, 0.0099) if male else rng.normal(0.1811, 0.0101)
        side = "left" if i in (5, 10) else "right"
        pool.append(Demonstrator(f"D{i + 1:02d}", "adult_male" if male else "adult_female", float(length), side))
    unseen = []
    for i in range(4):
        unseen.append(Demonstrator(f"H{i + 1:02d}", "adult_male", float(rng.normal(0.1933, 0.0099))))
    for i in range(4):
        unseen.append(Demonstrator(f"H{i + 5:02d}", "adult_female", float(rng.normal(0.1811, 0.0101))))
    unseen.append(Demonstrator("H09", "child", float(rng.normal(0.1287, 0.0084))))  # age 6 (Snyder)
    unseen.append(Demonstrator("H10", "child", float(rng.normal(0.1393, 0.0083))))  # age 8
    return pool, unseen


@dataclass(frozen=True)
class EpisodeSlot:
    split: str
    demonstrator: Demonstrator
    viewpoint: str
    validate: bool  # eval splits: must pass the oracle; training: flagged when it does not


@dataclass(frozen=True)
class ObjectUnit:
    object_id: str
    category: str
    seed: int
    slots: tuple[EpisodeSlot, ...]
    # a user's mesh (synth.user_objects) instead of a procedural object; never replaced when it fails
    mesh_file: str = ""
    units: str = "m"
    scale_to: float | None = None
    family: str = ""


def object_id(split: str, index: int) -> str:
    """The id of a split's ``index``-th object: test-NNN (every suite shares them), train-/val-NNNN."""
    return f"test-{index:03d}" if split == "test" else f"{split}-{index:04d}"


def plan_units(spec: SuiteSpec, seed: int = DEFAULT_SEED) -> list[ObjectUnit]:
    pool, unseen = _demonstrators(seed)
    units: list[ObjectUnit] = []
    # -- test objects: shared by every suite ---------------------------------------------
    n_obj, n_cases = spec.test_objects, spec.test_cases
    cats = _categories(n_obj, derive_seed(seed, "test-categories"))
    per_obj = [n_cases // n_obj + (1 if i < n_cases % n_obj else 0) for i in range(n_obj)]
    hs_slots: list[list[EpisodeSlot]] = [[] for _ in range(n_obj)]
    k = 0
    for d in unseen:
        for _ in range(spec.hand_scale_cases[1] if d.group == "child" else spec.hand_scale_cases[0]):
            hs_slots[k % n_obj].append(EpisodeSlot("hand-scale", d, DEFAULT_VIEWPOINT, True))
            k += 1
    vp_slots: list[list[EpisodeSlot]] = [[] for _ in range(n_obj)]
    rng = np.random.default_rng(derive_seed(seed, "test-demonstrators"))
    k = 0
    for vp in VIEWPOINTS:
        for _ in range(spec.viewpoint_cases):
            vp_slots[(k * 7 + 3) % n_obj].append(
                EpisodeSlot("viewpoint", pool[int(rng.integers(len(pool)))], vp, True))
            k += 1
    for i in range(n_obj):
        slots = [EpisodeSlot("test", pool[int(rng.integers(len(pool)))], DEFAULT_VIEWPOINT, True)
                 for _ in range(per_obj[i])]
        units.append(ObjectUnit(object_id("test", i), cats[i], derive_seed(seed, "object", "test", i),
                                tuple(slots + hs_slots[i] + vp_slots[i])))
    # -- training / validation objects: the first n of one long stream, so mini ⊂ full ------
    for split, n in (("val", spec.val_objects), ("train", spec.train_objects)):
        cats = _categories(max(n, 1), derive_seed(seed, f"{split}-categories"))
        rng = np.random.default_rng(derive_seed(seed, f"{split}-episodes"))
        counts = rng.integers(spec.episodes_per_object[0], spec.episodes_per_object[1] + 1, size=max(n, 1))
        for i in range(n):
            slots = tuple(EpisodeSlot(split, pool[int(rng.integers(len(pool)))], DEFAULT_VIEWPOINT, False)
                          for _ in range(int(counts[i])))
            units.append(ObjectUnit(object_id(split, i), cats[i], derive_seed(seed, "object", split, i), slots))
    return units


def _categories(n: int, seed: int) -> list[str]:
    """Categories for n objects in the paper's proportions, in a seeded order."""
    counts = category_counts(n)
    cats = [c for c in CATEGORY_SHARES for _ in range(counts[c])]
    rng = np.random.default_rng(seed)
    return [cats[i] for i in rng.permutation(len(cats))]


# ----------------------------------------------------------------------------- validation
def oracle_replay(ep, mesh, as_run: bool = True, env=None) -> dict[str, Any]:
    """Replay the paired UMI trajectory on the simulated robot; the physical-validation record.

    ``as_run``: replay exactly as a default `h2g-bench run --method oracle` will — the executor seed
    the run gives this episode (it drives the IK's random restarts) and the runner's plan check before
    execute's own (the SO(3) re-projection is not bit-idempotent, and contact physics amplifies 1e-16
    into 1e-3°). Otherwise executor seed 0 and one check: how revisions 2 and 3 were validated.

    ``env``: an ``ee_pose`` PlaceEnv to replay on, left open. :func:`_run_unit` passes one per object
    so that its replays reuse one compiled scene (a compile was 7 % of generation's CPU time); a
    reused scene's dynamics equal a fresh compile's bit for bit (``Simulation.set_episode_poses``),
    as the runner's persistent workers rely on too. None: a fresh env, closed after.
    """
    from h2g_bench.plan import umi_plan
    from h2g_bench.seeding import DEFAULT_RUN_SEED, executor_seed
    from h2g_bench.sim.executor import execute

    plan, seed = umi_plan(ep), 0
    if as_run:
        plan, seed = plan.validate(), executor_seed(DEFAULT_RUN_SEED, ep.id)
    own = env is None
    if own:
        env = make_replay_env()
    try:
        res = execute(env, plan, ep, seed=seed, mesh=mesh)
    finally:
        if own:
            env.close()
    m = res.metrics
    ok = bool(m["success"] and m["topa_deg"] <= ORACLE_MAX_TOPA_DEG and not m.get("object_dropped", False)
              and res.status == "ok")
    return {"valid": ok, "success": bool(m["success"]), "topa_deg": float(m["topa_deg"]),
            "position_error_m": float(m["position_error_m"]), "status": res.status, "arm": res.arm}


# ----------------------------------------------------------------------------- build
def slot_motion(unit: ObjectUnit, s_idx: int, cfg: GeneratorConfig, attempt: int = 0,
                can_flip: bool | None = None, evaluation: bool = False) -> str | None:
    """The motion take ``attempt`` of a slot asks for, or None where the take draws its own.

    The first ``cfg.slot_motion_takes`` takes (``cfg.eval_slot_motion_takes`` for an ``evaluation``
    slot, where set) ask for the slot's motion, drawn from the unit's seed
    and the slot's index only, so a test can recompute it. With ``cfg.flip_capable_share`` the draw
    is from :func:`~h2g_bench.synth.generator.capable_mix` for whether the object ``can_flip`` (so a
    replaced object keeps the slot's motion unless it can flip where the other could not, or back).
    """
    takes = cfg.eval_slot_motion_takes if evaluation and cfg.eval_slot_motion_takes else cfg.slot_motion_takes
    if attempt >= takes:
        return None
    rng = np.random.default_rng(derive_seed(unit.seed, s_idx, "motion"))
    if cfg.flip_capable_share > 0:
        if can_flip is None:
            raise ValueError("slot_motion: flip_capable_share needs whether the object can flip")
        return draw_motion(cfg, rng, capable_mix(cfg, can_flip))
    return draw_motion(cfg, rng)


def _asked_motion(unit: ObjectUnit, s_idx: int, cfg: GeneratorConfig, asset: ObjectAsset, attempt: int) -> str | None:
    """:func:`slot_motion` for take ``attempt`` of a slot on this object (whether it can flip, where the
    config asks; whether the slot is an evaluation case)."""
    can_flip = asset.can_flip(cfg.flip_min_tilt_deg) if cfg.flip_capable_share > 0 else None
    return slot_motion(unit, s_idx, cfg, attempt, can_flip, unit.slots[s_idx].validate)


def _fill_slot(unit: ObjectUnit, s_idx: int, slot: EpisodeSlot, obj_try: int, asset: ObjectAsset, mesh,
               family: str, root: Path, cfg: GeneratorConfig, attempts: range,
               rejected: dict[str, int], replay_env=None) -> dict[str, Any] | None:
    """Try the given attempt numbers for one slot; the manifest row of the first take that is kept.

    Attempt ``a`` of a slot always draws from the same seed, so extending the range only adds takes.
    ``replay_env``: the env the oracle replays on (:func:`oracle_replay`).
    """
    ep_id = f"{unit.object_id}-{s_idx:02d}"
    for attempt in attempts:
        seed = derive_seed(unit.seed, obj_try, s_idx, attempt)
        try:
            ep = generate_episode(asset, slot.demonstrator, slot.viewpoint, ep_id, seed, cfg,
                                  kind=_asked_motion(unit, s_idx, cfg, asset, attempt))
        except Rejected as e:
            key = str(e).split(" (")[0][:60]
            rejected[key] = rejected.get(key, 0) + 1
            continue
        replay = oracle_replay(ep, mesh, as_run=cfg.validation_replay == "as_run", env=replay_env)
        ep.extra["oracle_replay"] = replay
        if slot.validate and not replay["valid"]:
            rejected["oracle replay failed"] = rejected.get("oracle replay failed", 0) + 1
            continue
        rel = f"episodes/{ep_id}.npz"
        sha = save_episode(ep, root / rel)
        return {
            "episode_id": ep_id, "object_id": unit.object_id, "split": slot.split,
            "category": unit.category, "demonstrator": slot.demonstrator.group,
            "demonstrator_id": slot.demonstrator.id, "viewpoint": slot.viewpoint,
            "grasp_type": ep.attrs["grasp_type"], "pair_similarity": f"{ep.attrs['pair_similarity']:.6f}",
            "rotation_deg": f"{ep.extra['rotation_deg']:.3f}", "flagged": "0" if replay["valid"] else "1",
            "file": rel, "sha256": sha, "motion": ep.extra["motion"], "family": family,
            "hand_scale": f"{ep.attrs['hand_scale']:.4f}", "attempt": attempt,
        }
    return None


def _run_unit(args: tuple[ObjectUnit, str, dict]) -> dict[str, Any]:
    unit, root_s, cfg_d = args
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    root = Path(root_s)
    record_path = root / "units" / f"{unit.object_id}.json"
    if record_path.exists():
        return json.loads(record_path.read_text())
    cfg = GeneratorConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg_d.items()})
    t0 = time.perf_counter()
    replay_env = make_replay_env()
    try:
        record = {**_build_unit(unit, root, cfg, replay_env), "seconds": time.perf_counter() - t0}
    finally:
        replay_env.close()
    atomic_write_json(record_path, record)
    return record


def make_replay_env(scene_cache: int = 1):
    """An env for :func:`oracle_replay` to share across episodes, keeping ``scene_cache`` compiled
    scenes (a unit's replays are all of one object, so one)."""
    from h2g_bench.envs.place import PlaceEnv

    return PlaceEnv(scene_cache=scene_cache)


# How often a take of each motion plans, on revision 3's evaluation objects (docs/data.md, "The placement
# funnel": flips 1.7 %, in-plane rotations 5.4 %, transfers 9.2 %): the order _fail_first tries slots in.
_FAIL_FIRST = {"flip": 0, "in_plane": 1, "transfer": 2}


def _fail_first(unit: ObjectUnit, asset: ObjectAsset, cfg: GeneratorConfig) -> list[int]:
    """The unit's slot indices, those asking for the motion that fails most first (stable otherwise).

    Why: an object is replaced once more than a third of its slots are empty (:func:`_build_unit`), and
    trying its likeliest failures first finds that out before the slots it would fill are paid for. The
    order changes no episode: each take draws from its own seed, and the rows are sorted by id. Slots
    that ask for no motion of their own (``slot_motion_takes=0``, revisions 2, 3) keep their order.
    """
    asks = [_asked_motion(unit, s, cfg, asset, 0) for s in range(len(unit.slots))]
    return sorted(range(len(unit.slots)), key=lambda s: _FAIL_FIRST.get(asks[s] or "", len(_FAIL_FIRST)))


def _build_unit(unit: ObjectUnit, root: Path, cfg: GeneratorConfig, replay_env) -> dict[str, Any]:
    """One object's episodes (replacing a procedural object that has too few), and their record (less
    the seconds, which :func:`_run_unit` adds)."""
    rejected: dict[str, int] = {}
    rows: list[dict[str, Any]] = []
    asset = None
    for obj_try in range(1 if unit.mesh_file else 6):  # a procedural object with no task is replaced
        if unit.mesh_file:
            family, mesh = unit.family, _user_mesh(unit)
        else:
            rng = np.random.default_rng(derive_seed(unit.seed, "mesh", obj_try))
            family, mesh = make_object(unit.category, rng)
        # validate against exactly what evaluation will load: the mesh as written to disk
        mesh_path = root / "objects" / unit.object_id / "mesh.obj"
        atomic_write_bytes(mesh_path, obj_bytes(mesh))
        mesh = load_mesh(mesh_path)
        asset = ObjectAsset.build(unit.object_id, unit.category, family, mesh, derive_seed(unit.seed, "asset", obj_try),
                                  cfg.object_points)
        rows = []
        missing: list[int] = []
        last_try = obj_try == 5 or bool(unit.mesh_file)  # (a user's object is never replaced)
        for s_idx in _fail_first(unit, asset, cfg):
            slot = unit.slots[s_idx]
            row = _fill_slot(unit, s_idx, slot, obj_try, asset, mesh, family, root, cfg,
                             range(cfg.max_attempts_per_episode), rejected, replay_env)
            if row is None:
                missing.append(s_idx)
                if not last_try and len(missing) > len(unit.slots) // 3:
                    # Replaced whatever the other slots give: each slot's takes draw from their own seeds
                    # (derive_seed(unit, obj_try, slot, attempt)), so skipping them changes no episode the
                    # dataset keeps, only the rejection counts of a try that is thrown away.
                    break
            else:
                rows.append(row)
        if last_try or len(missing) <= len(unit.slots) // 3:
            break
        rejected["object replaced"] = rejected.get("object replaced", 0) + 1
        for row in rows:  # the next object rewrites the slots it fills; the others would stay behind, unlisted
            (root / row["file"]).unlink(missing_ok=True)
    # An evaluation case that is still empty is recorded again on the same object until one take
    # passes the oracle (the protocol's fixed split sizes); the object was already judged above on the
    # standard budget, so this top-up never changes which object a unit keeps.
    extra = range(cfg.max_attempts_per_episode, cfg.max_attempts_per_episode + cfg.eval_extra_attempts)
    for s_idx in sorted(missing):
        if unit.slots[s_idx].validate:
            row = _fill_slot(unit, s_idx, unit.slots[s_idx], obj_try, asset, mesh, family, root, cfg, extra,
                             rejected, replay_env)
            if row is not None:
                rows.append(row)
    rows.sort(key=lambda r: r["episode_id"])
    assert asset is not None
    return {"object_id": unit.object_id, "category": unit.category, "family": rows[0]["family"] if rows else "",
            "rows": rows, "rejected": rejected, "slots": len(unit.slots)}


def _user_mesh(unit: ObjectUnit):
    """A user's mesh in metres, repaired, centred on its centroid (CAD origins are often elsewhere)."""
    mesh = load_mesh(unit.mesh_file, units=unit.units, scale_to=unit.scale_to, merge_parts=True)
    mesh = mesh.copy()
    mesh.apply_translation(-mesh.centroid)
    return mesh


def plan_user_units(objects: list, seed: int = DEFAULT_SEED, test_cases: int = 4,
                    train_episodes: int = 3) -> list[ObjectUnit]:
    """One unit per user object (synth.user_objects, splits assigned): ``test_cases`` oracle-validated
    cases per test object, ``train_episodes`` per train / val object, demonstrators as the suites draw them."""
    pool, _unseen = _demonstrators(seed)
    rng = np.random.default_rng(derive_seed(seed, "user-demonstrators"))
    units = []
    for o in objects:
        evaluation = o.split == "test"
        n = test_cases if evaluation else train_episodes
        slots = tuple(EpisodeSlot(o.split, pool[int(rng.integers(len(pool)))], DEFAULT_VIEWPOINT, evaluation)
                      for _ in range(n))
        units.append(ObjectUnit(o.object_id, o.category, derive_seed(seed, "object", "user", o.object_id), slots,
                                mesh_file=o.file, units=o.units, scale_to=o.scale_to, family=o.family))
    return units


def build_user_dataset(root: str | Path, objects: list, name: str, seed: int = DEFAULT_SEED, workers: int = 1,
                       test_cases: int = 4, train_episodes: int = 3, progress: bool = True,
                       revision: int = GENERATOR_REVISION) -> Path:
    """A dataset from a user's objects (read and checked by synth.user_objects.read_library)."""
    from tqdm import tqdm

    from h2g_bench.synth.user_objects import assign_splits

    cfg = generator_config(revision)
    root = Path(root)
    objects = assign_splits(objects, seed)
    units = plan_user_units(objects, seed, test_cases, train_episodes)
    t0 = time.perf_counter()
    bar = tqdm(total=len(units), desc=f"generating {name}", unit="object", disable=not progress)
    records = run_units(units, root, cfg, workers, on_record=lambda _rec: bar.update())
    bar.close()
    short = [{"object_id": r["object_id"], "kept": len(r["rows"]), "planned": r["slots"], "rejected": r["rejected"]}
             for r in records if len(r["rows"]) < r["slots"]]
    _write_dataset(root, name, name, records, cfg, revision, seed, t0,
                   {"source": {"objects": sorted(o.file for o in objects), "test_cases": test_cases,
                               "train_episodes": train_episodes}, "objects_short_of_cases": short})
    return root


def evaluation_only(unit: ObjectUnit) -> bool:
    """Whether every slot of the unit is an evaluation case (a ``test-NNN`` object)."""
    return all(s.split in EVAL_SPLITS for s in unit.slots)


def evaluation_revision(revision: int) -> int:
    """The revision whose evaluation splits ``revision`` uses (:data:`EVALUATION_REVISION`; itself by default)."""
    return EVALUATION_REVISION.get(revision, revision)


def run_units(units: list[ObjectUnit], root: str | Path, cfg: GeneratorConfig, workers: int = 1,
              on_record: Callable[[dict[str, Any]], None] | None = None,
              eval_cfg: GeneratorConfig | None = None) -> list[dict[str, Any]]:
    """Build (or read back) every unit into ``root``, in-process or on a spawn pool; their records.
    ``eval_cfg``: the preset of the evaluation-only units, where it is not ``cfg`` (:data:`EVALUATION_REVISION`)."""
    (Path(root) / "units").mkdir(parents=True, exist_ok=True)
    cfgs = {False: cfg.to_json(), True: (eval_cfg or cfg).to_json()}
    args = [(u, str(root), cfgs[evaluation_only(u)]) for u in units]

    def collect(results: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
        records = []
        for rec in results:
            records.append(rec)
            if on_record:
                on_record(rec)
        return records

    if workers <= 1:
        return collect(map(_run_unit, args))
    with mp.get_context("spawn").Pool(workers, initializer=single_threaded) as pool:
        return collect(pool.imap_unordered(_run_unit, args))


def generator_config(revision: int = GENERATOR_REVISION) -> GeneratorConfig:
    """The preset of a generator revision."""
    known = {**REVISIONS, **DRAFT_REVISIONS}
    if revision not in known:
        raise ValueError(f"unknown generator revision {revision}; known: {', '.join(map(str, known))} "
                         f"(drafts: {', '.join(map(str, DRAFT_REVISIONS)) or 'none'})")
    return known[revision]


def revision_tag(revision: int) -> str:
    """``g3`` for a listed revision; ``g4-draft-<hash>`` for a draft, naming the preset it was built with."""
    if revision not in DRAFT_REVISIONS:
        return f"g{revision}"
    # the fields the preset sets away from GeneratorConfig's defaults: a field added later with its
    # default (which changes nothing generated) leaves the tag, and a built draft cache, as it was
    defaults = GeneratorConfig().to_json()
    changed = {k: v for k, v in DRAFT_REVISIONS[revision].to_json().items() if defaults.get(k) != v}
    preset = json.dumps(changed, sort_keys=True).encode()
    return f"g{revision}-draft-{hashlib.sha256(preset).hexdigest()[:8]}"


def build_dataset(root: str | Path, suite: str = "mini", seed: int = DEFAULT_SEED, workers: int = 1,
                  config: GeneratorConfig | None = None, progress: bool = True,
                  revision: int = GENERATOR_REVISION, eval_from_pack: bool = True) -> Path:
    """Generate (or finish generating) a suite's dataset into ``root``.

    ``config`` overrides the revision's preset (experiments); the dataset then still names ``revision``
    but records the config it was really built with. ``eval_from_pack``: where the suite has a committed
    eval pack (and no ``config`` override), its evaluation units are copied from the pack instead of
    generated (:func:`units_from_pack`), so only the training and validation objects cost CPU: on
    revision 4 that is about a tenth of ``mini``'s generation, and the evaluation splits are the
    benchmark's one test set on every machine. ``False`` regenerates them here (to check that this
    machine reproduces the pack: the dataset's hash then equals the pack's ``source_content_hash``).
    """
    from tqdm import tqdm

    spec = SUITES[suite]
    cfg = config or generator_config(revision)
    # a revision that keeps an earlier one's evaluation splits builds them with that one's preset
    eval_cfg = cfg if config is not None else generator_config(evaluation_revision(revision))
    root = Path(root)
    (root / "units").mkdir(parents=True, exist_ok=True)
    units = plan_units(spec, seed)
    pack = committed_pack(pack_name(suite, seed, revision)) if eval_from_pack and config is None else None
    if not eval_from_pack:  # asked to generate them here: units copied earlier are generated now
        for rec in (root / "units").glob("*.json"):
            if json.loads(rec.read_text()).get("from_pack"):
                rec.unlink()
    if pack is not None:
        units_from_pack(units, pack, root)
    t0 = time.perf_counter()
    bar = tqdm(total=len(units), desc=f"generating {suite}", unit="object", disable=not progress)
    records = run_units(units, root, cfg, workers, on_record=lambda _rec: bar.update(), eval_cfg=eval_cfg)
    bar.close()
    copied = [r["from_pack"] for r in records if r.get("from_pack")]
    extra = {"eval_from_pack": {"pack": copied[0], "units": len(copied)}} if copied else {}
    if eval_cfg != cfg:
        extra["evaluation_generator"] = {"revision": evaluation_revision(revision), "config": eval_cfg.to_json()}
    _write_dataset(root, f"h2g-synth-{suite}", suite, records, cfg, revision, seed, t0, extra)
    return root


def units_from_pack(units: list[ObjectUnit], pack: Path, root: Path) -> list[str]:
    """Write the records of the evaluation-only units (every ``test-NNN`` object) from a committed eval
    pack into ``root``: each unit's episode files byte for byte, its object folder, and its manifest rows;
    :func:`run_units` then reads them back instead of generating. The object ids copied.

    A unit already recorded in ``root`` (generated here, or copied before) is left as it is: a resumed
    build never mixes the two for one object. The record says ``from_pack``; its ``rejected`` counts are
    the pack's build's and are not known here (empty), so ``dataset.json``'s rejections cover only what
    was generated here.
    """
    from h2g_bench.data.io import Dataset
    from h2g_bench.synth.eval_packs import copy_episodes

    packed = Dataset(pack)
    by_object: dict[str, list[dict[str, Any]]] = {}
    for r in packed.rows.values():
        by_object.setdefault(r["object_id"], []).append(dict(r))
    copied = []
    for unit in units:
        if not evaluation_only(unit):
            continue
        record_path = root / "units" / f"{unit.object_id}.json"
        if record_path.exists():
            continue
        if not packed.mesh_path(unit.object_id).exists():
            raise DatasetError(pack / "objects", unit.object_id, "the eval pack lacks this evaluation object's mesh")
        rows = sorted(by_object.get(unit.object_id, []), key=lambda r: r["episode_id"])
        copy_episodes(packed, rows, root, objects=[unit.object_id])  # the mesh even where no case was kept
        record = {"object_id": unit.object_id, "category": unit.category,
                  "family": rows[0].get("family", "") if rows else "", "rows": rows, "rejected": {},
                  "slots": len(unit.slots), "seconds": 0.0, "from_pack": pack.name}
        atomic_write_json(record_path, record)
        copied.append(unit.object_id)
    return copied


def _write_dataset(root: Path, name: str, suite: str, records: list[dict[str, Any]], cfg: GeneratorConfig,
                   revision: int, seed: int, t0: float, extra: dict[str, Any] | None = None) -> None:
    """manifest.csv and dataset.json from the units' records (the dataset is complete once this is written)."""
    rows = [r for rec in records for r in rec["rows"]]
    write_manifest(root / "manifest.csv", rows)
    rejected: dict[str, int] = {}
    for rec in records:
        for k, v in rec["rejected"].items():
            rejected[k] = rejected.get(k, 0) + v
    counts = {s: sum(1 for r in rows if r["split"] == s) for s in ("train", "val", *EVAL_SPLITS)}
    meta = {
        "name": name,
        "suite": suite,
        "format_version": FORMAT_VERSION,
        "generator": {"revision": revision, "seed": seed, "config": cfg.to_json()},
        "counts": {"episodes": len(rows), "objects": len(records), **counts,
                   "flagged": sum(1 for r in rows if r["flagged"] == "1")},
        "rejections": dict(sorted(rejected.items())),
        "generation_seconds_this_run": round(time.perf_counter() - t0, 1),
        "content_hash": dataset_hash(root),
        # the bytes are reproducible on this platform only (h2g_bench.numeric_platform)
        "numeric_platform": numeric_platform(),
        **(extra or {}),
    }
    atomic_write_json(root / "dataset.json", meta)


def suite_root(suite: str, seed: int = DEFAULT_SEED, revision: int = GENERATOR_REVISION) -> Path:
    return cache_dir() / "datasets" / f"h2g-synth-{suite}-v{FORMAT_VERSION}-{revision_tag(revision)}-seed{seed}"


# Suites whose evaluation splits are another suite's, case for case (the same test objects, slots and
# seeds: SuiteSpec's evaluation fields are equal and plan_units derives them from the seed alone), so they
# are served by its eval pack: `full` then generates only its 1,214 training and validation objects.
SHARED_EVALUATION = {"full": "mini"}


def pack_name(suite: str, seed: int = DEFAULT_SEED, revision: int = GENERATOR_REVISION) -> str:
    """The folder name of the suite's committed eval pack (:mod:`h2g_bench.synth.eval_packs`): the pack of
    the revision whose evaluation splits it uses (:func:`evaluation_revision`)."""
    return f"{SHARED_EVALUATION.get(suite, suite)}-{revision_tag(evaluation_revision(revision))}-seed{seed}"


def eval_dataset(suite: str, seed: int, revision: int, split: str) -> Path | None:
    """Where ``split`` can be evaluated without generating anything: the suite generated here (for an
    evaluation split, with the committed pack's bytes where they differ: :func:`served_suite`), else for
    an evaluation split the committed eval pack; None when neither exists."""
    root = suite_root(suite, seed, revision)
    if (root / "dataset.json").exists():
        return served_suite(root, pack_name(suite, seed, revision)) if split in EVAL_SPLITS else root
    return committed_pack(pack_name(suite, seed, revision)) if split in EVAL_SPLITS else None


def served_suite(root: Path, name: str) -> Path:
    """A suite generated here as the benchmark evaluates it: ``root`` when its evaluation splits are the
    committed pack's (or there is no pack), else a copy beside it whose evaluation splits are the pack's
    bytes (eval_packs.with_committed_eval_splits, written once), with each difference reported.

    Why: on another numeric platform the regenerated test episodes are other bytes, and a score on them
    would sit on the leaderboard as if it measured the same test set. Training stays on what was
    generated here; only the evaluation splits, the benchmark's one test set, come from the pack."""
    lines = compare_with_pack(root, name)  # verifies the pack's hash where there is one
    has_pack = (packs_dir() / name / "dataset.json").exists()
    for line in lines:  # without a pack: the splits that differ from what the committed rows scored
        print(f"[h2g-bench] warning: {line}{'; evaluating on the committed split' if has_pack else ''}",
              file=sys.stderr)
    if not has_pack or not lines:
        return root
    from h2g_bench.synth.eval_packs import with_committed_eval_splits

    return with_committed_eval_splits(root, name, root.with_name(root.name + "-served"))


def ensure_suite(suite: str = "mini", seed: int = DEFAULT_SEED, workers: int | None = None,
                 progress: bool = True, revision: int = GENERATOR_REVISION, split: str | None = None) -> Path:
    """The suite's dataset folder, generating it first when it is missing or unfinished. With an
    evaluation ``split`` (all that is needed), the committed eval pack serves when the suite is not
    generated here, and its evaluation splits replace those generated here where they differ
    (:func:`served_suite`; each difference is reported)."""
    if suite not in SUITES:
        raise ValueError(f"unknown suite '{suite}'; known: {', '.join(SUITES)}")
    generator_config(revision)
    root = suite_root(suite, seed, revision)
    if (root / "dataset.json").exists():
        return root if split is None else eval_dataset(suite, seed, revision, split)
    if split is not None:
        pack = eval_dataset(suite, seed, revision, split)
        if pack is not None:
            if progress:
                print(f"[h2g-bench] evaluating on the committed '{suite}' evaluation splits ({pack}); nothing to generate")
            return pack
    if progress:
        print(f"[h2g-bench] generating the '{suite}' suite into {root} (first use; cached afterwards)")
    out = build_dataset(root, suite, seed, workers=workers or max(1, (os.cpu_count() or 1)), progress=progress,
                        revision=revision)
    if split in EVAL_SPLITS:
        return served_suite(out, pack_name(suite, seed, revision))
    for line in compare_with_pack(out, pack_name(suite, seed, revision)):
        print(f"[h2g-bench] warning: {line}", file=sys.stderr)
    return out
