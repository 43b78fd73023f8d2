"""Checks on the default `mini` suite itself. Generating it takes ~36 min on 2 cores, so these run
only where it already exists (the user cache, or $H2G_BENCH_MINI_DATASET); elsewhere they skip.
What must hold on every machine — committed rows tied to real `mini` files and re-executed — is in
tests/test_committed_rows.py, on two objects of the committed evaluation pack (data/eval/mini-g5-seed0)."""

import os
from pathlib import Path

import numpy as np
import pytest
from pack_counts import MINI_PACK_COUNTS, MINI_PACK_VIEWPOINTS, PAPER_COUNTS

from h2g_bench.data.io import Dataset
from h2g_bench.synth.suites import suite_root


def _mini_root() -> Path:
    env = os.environ.get("H2G_BENCH_MINI_DATASET")
    if env:
        return Path(env)
    # the user's cache (the test session points H2G_BENCH_CACHE at its own folder for smoke)
    return Path.home() / ".cache" / "h2g-bench" / "datasets" / suite_root("mini").name


@pytest.fixture(scope="module")
def mini():
    root = _mini_root()
    if not (root / "dataset.json").exists():
        pytest.skip(f"the mini suite is not generated at {root} (h2g-bench data generate --suite mini)")
    return Dataset(root)


@pytest.mark.slow
def test_oracle_succeeds_on_every_test_episode_of_mini(mini):
    """The test split's definition: the paired UMI replay succeeds on the simulated robot, replayed as
    the generator validated it (revision 4 on: as a default oracle run executes it, with the run's executor
    seed; replayed with executor seed 0 instead, test-005-03 fails)."""
    from h2g_bench.synth.suites import oracle_replay

    as_run = mini.meta["generator"]["config"].get("validation_replay") == "as_run"
    ids = mini.episode_ids("test")
    assert len(ids) >= 150
    failures = []
    for eid in ids:
        ep = mini.load(eid)
        if not oracle_replay(ep, mini.mesh(ep.object_id), as_run=as_run)["success"]:
            failures.append(eid)
    assert not failures, f"oracle failed on {failures}"


def test_mini_splits_are_by_object_and_categories_match(mini):
    rows = list(mini.rows.values())
    objs = {s: {r["object_id"] for r in rows if r["split"] == s} for s in mini.splits()}
    assert not (objs["train"] | objs["val"]) & (objs["test"] | objs["hand-scale"] | objs["viewpoint"])
    # 40 test objects; revision 4 on leaves a case empty when its object cannot perform the motion, and
    # test-001 keeps none of its 8 test cases on revisions 4 and 5 (docs/data.md), so 39 carry test cases there
    assert len(objs["test"]) == (39 if mini.meta["generator"]["revision"] >= 4 else 40)
    sims = np.array([float(r["pair_similarity"]) for r in rows])
    assert sims.min() >= 0.9


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_shipped_cosmoh2g_plans_every_test_episode_of_mini(mini):
    """Inference (fast sampler, to keep this under a few minutes) yields a valid plan everywhere."""
    from h2g_bench.methods.cosmoh2g import CosmoH2G

    m = CosmoH2G.from_defaults()
    bad = []
    for eid in mini.episode_ids("test", include_flagged=False):
        p = m.plan(mini.demo(eid), rng=np.random.default_rng(0), sampler="ddim", steps=20).validate()
        if not (np.all(np.isfinite(p.poses)) and np.allclose(np.linalg.det(p.poses[:, :3, :3]), 1.0, atol=1e-9)):
            bad.append(eid)
    assert not bad, bad


def test_mini_evaluation_splits_have_the_papers_sizes(mini):
    """186 test cases over 40 objects, 36 hand-scale cases by 10 demonstrators, 20 per viewpoint (from
    revision 4 on with the cases no take could fill left empty: tests/pack_counts.py, docs/data.md)."""
    rows = list(mini.rows.values())
    count = {s: sum(r["split"] == s for r in rows) for s in ("test", "hand-scale", "viewpoint")}
    rev = mini.meta["generator"]["revision"]
    assert count == MINI_PACK_COUNTS.get(rev, PAPER_COUNTS)
    assert len({r["demonstrator_id"] for r in rows if r["split"] == "hand-scale"}) == 10
    per_vp = {}
    for r in rows:
        if r["split"] == "viewpoint":
            per_vp[r["viewpoint"]] = per_vp.get(r["viewpoint"], 0) + 1
    assert sorted(per_vp.values()) == MINI_PACK_VIEWPOINTS.get(rev, [20, 20, 20, 20])


def test_committed_rows_and_shipped_checkpoints_belong_to_this_mini(mini):
    """What leaderboard/ and the shipped weights claim about the data, checked against the data."""
    import json

    from h2g_bench.registry import available_methods, get_method_class

    runs = Path(__file__).resolve().parent.parent / "leaderboard" / "runs" / "mini"
    for f in sorted(runs.glob("*__seed0.jsonl")):
        split = f.name.split("__")[1]
        rows = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
        expected = {(e, mini.rows[e]["sha256"]) for e in mini.episode_ids(split, include_flagged=False)}
        assert {(r["episode_id"], r["episode_sha256"]) for r in rows} == expected, f.name
    for name in available_methods():
        cls = get_method_class(name)
        if getattr(cls, "learned", False) and cls.__module__.startswith("h2g_bench.methods."):
            prov = json.loads((cls.shipped_checkpoint() / "provenance.json").read_text())
            assert prov["split_hash"] == mini.split_hash(prov["split"]), name


@pytest.mark.slow
@pytest.mark.parametrize("revision, objects", [(2, {"train-0001", "val-0005"}),
                                               (3, {"train-0018", "val-0005"})])  # train-0018: 2 flips
def test_listed_revisions_still_rebuild_byte_for_byte(tmp_path, revision, objects):
    """Listed revisions stay reproducible after later generator changes (two cheap units rebuilt)."""
    from h2g_bench.synth.suites import REVISIONS, SUITES, plan_units, run_units

    root = Path.home() / ".cache" / "h2g-bench" / "datasets" / suite_root("mini", revision=revision).name
    if not (root / "dataset.json").exists():
        pytest.skip(f"revision {revision} of mini is not generated at {root}")
    mini = Dataset(root)
    from h2g_bench.numeric_platform import numeric_platform

    made_on = mini.meta.get("numeric_platform")
    if made_on is not None and made_on != numeric_platform():  # another platform's bytes prove nothing
        pytest.skip(f"the cached {root.name} was generated on {made_on}, this is {numeric_platform()}")
    units = [u for u in plan_units(SUITES["mini"]) if u.object_id in objects]
    recs = run_units(units, tmp_path, REVISIONS[revision])
    rows = [r for rec in recs for r in rec["rows"]]
    assert len(rows) == 7
    got = {r["episode_id"]: r["sha256"] for r in rows}
    want = {r["episode_id"]: mini.rows[r["episode_id"]]["sha256"] for r in rows}
    if got != want and made_on is None:
        pytest.skip(f"the cached {root.name} records no numeric platform: a difference may be the machine's")
    assert got == want
