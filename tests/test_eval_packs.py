"""Committed evaluation splits (issue 19 item 6): one test set for everyone, loaded with a hash check,
used when the suite is not generated here, compared with a regeneration."""

from __future__ import annotations

import csv
import json
import shutil

import pytest
from pack_counts import MINI_PACK_COUNTS
from platform_goldens import expect_exact

from h2g_bench.data.io import Dataset
from h2g_bench.data.schema import DatasetError
from h2g_bench.synth.eval_packs import EVAL_SPLITS, committed_pack, compare_with_pack, packs_dir
from h2g_bench.synth.suites import pack_name

NAME = pack_name("smoke")  # the default revision's, what the smoke fixtures are


def test_the_committed_smoke_pack_loads_matches_its_hash_and_holds_only_the_evaluation_splits(smoke):
    root = committed_pack(NAME)
    assert root is not None and root.parent == packs_dir()
    pack = Dataset(root, verify_hashes=True)  # every episode file against its manifest row
    assert pack.splits() == sorted(EVAL_SPLITS)
    # recorded: a checkpoint's staleness check works (a regeneration here is another platform's bytes)
    expect_exact("smoke-train-split", smoke.split_hash("train"), pack.split_hash("train"), root / "dataset.json")
    from h2g_bench.registry import make_method, stale_warning

    warning = stale_warning(make_method("cosmoh2g"), pack)  # trained on mini's train split, not smoke's
    assert warning and pack.split_hash("train")[:12] in warning and "missing" not in warning


def test_every_listed_pack_is_committed_and_loads_with_its_hash():
    from h2g_bench.synth.eval_packs import PACK_HASHES

    for name in PACK_HASHES:
        root = committed_pack(name)  # refused (None or an error) unless its content hash is the listed one
        assert root is not None, name
        pack = Dataset(root, verify_hashes=True)
        assert pack.splits() == sorted(EVAL_SPLITS), name
        assert pack.meta["generator"]["revision"] == int(name.split("-g")[1].split("-")[0]), name


def test_the_committed_pack_equals_this_machines_regeneration(smoke_generated):
    """Bit for bit on the platform that made the pack (or this platform's recording of its regeneration);
    wherever the two differ, the run's report names each differing split."""
    root = committed_pack(NAME)
    pack = Dataset(root)
    smoke = Dataset(smoke_generated)
    fresh = {s: smoke.split_hash(s) for s in EVAL_SPLITS}
    expect_exact("smoke-eval-splits", fresh, {s: pack.split_hash(s) for s in EVAL_SPLITS}, root / "dataset.json")
    differing = [s for s in EVAL_SPLITS if fresh[s] != pack.split_hash(s)]
    lines = compare_with_pack(smoke.root, NAME)
    assert [line.split("'")[1] for line in lines] == differing, lines


def _copy(tmp_path, monkeypatch):
    dst = tmp_path / "packs"
    shutil.copytree(packs_dir(), dst)
    monkeypatch.setenv("H2G_BENCH_EVAL_PACKS", str(dst))
    return dst / NAME


def test_a_changed_or_unlisted_pack_is_refused(tmp_path, monkeypatch):
    root = _copy(tmp_path, monkeypatch)
    with open(root / "manifest.csv") as f:
        rows = list(csv.DictReader(f))
    rows[0]["sha256"] = "0" * 64  # an episode swapped under the same name
    with open(root / "manifest.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(DatasetError, match="was changed"):
        committed_pack(NAME)
    shutil.copytree(root, root.with_name("smoke-g9-seed0"))
    with pytest.raises(DatasetError, match="not listed"):
        committed_pack("smoke-g9-seed0")


def test_a_regeneration_that_differs_from_the_pack_is_reported(tmp_path):
    copy = tmp_path / "here"
    shutil.copytree(committed_pack(NAME), copy)  # the pack's own bytes, less one test episode
    first = Dataset(copy).episode_ids("test")[0]
    rows = [r for r in Dataset(copy).rows.values() if r["episode_id"] != first]
    from h2g_bench.data.io import write_manifest

    write_manifest(copy / "manifest.csv", rows)
    lines = compare_with_pack(copy, NAME)
    assert len(lines) == 1 and "'test' split generated here" in lines[0] and "not comparable" in lines[0]


def test_a_run_and_gym_make_on_an_empty_cache_use_the_pack_and_generate_nothing(tmp_path, monkeypatch, capsys):
    import gymnasium as gym

    from h2g_bench.cli import main

    cache = tmp_path / "cache"
    monkeypatch.setenv("H2G_BENCH_CACHE", str(cache))
    out = tmp_path / "runs"
    assert main(["run", "--method", "noop", "--suite", "smoke", "--split", "test", "--out", str(out), "--quiet",
                 "--workers", "1"]) == 0
    assert "committed 'smoke' evaluation splits" in capsys.readouterr().out
    assert not (cache / "datasets").exists() or not any((cache / "datasets").iterdir())  # nothing generated
    rows = [json.loads(line) for line in (out / "smoke" / "noop__test__seed0.jsonl").read_text().splitlines()]
    pack = Dataset(committed_pack(NAME))
    assert {(r["episode_id"], r["episode_sha256"]) for r in rows} == {
        (e, pack.rows[e]["sha256"]) for e in pack.episode_ids("test", include_flagged=False)}
    env = gym.make("H2G-Place-v0", suite="smoke", split="viewpoint")
    assert env.unwrapped.dataset.root == committed_pack(NAME)
    env.close()
    with pytest.raises(FileNotFoundError, match="data generate --suite smoke"):
        gym.make("H2G-Place-v0", suite="smoke", split="train")  # training data is never committed


def test_the_scored_splits_are_those_the_committed_leaderboard_rows_scored():
    from pathlib import Path

    from h2g_bench.data.io import split_hash
    from h2g_bench.run_files import read_rows
    from h2g_bench.synth.eval_packs import SCORED_SPLITS, scored_split_hash

    runs = Path(__file__).resolve().parent.parent / "leaderboard" / "runs" / "mini"
    pack = committed_pack(pack_name("mini"))  # from revision 4 on the rows score the committed pack
    scored = SCORED_SPLITS.get(pack_name("mini")) or {s: scored_split_hash(Dataset(pack), s) for s in EVAL_SPLITS}
    seen = 0
    for f in sorted(runs.glob("*__seed0.jsonl")):
        rows = read_rows(f)
        assert split_hash((r["episode_id"], r["episode_sha256"]) for r in rows) == scored[rows[0]["split"]], f.name
        seen += 1
    assert seen  # every committed run (their list: test_committed_leaderboard)


def test_without_a_pack_a_suite_generated_here_is_compared_with_what_the_leaderboard_scored(smoke, monkeypatch):
    from h2g_bench.synth import eval_packs

    here = {s: eval_packs.scored_split_hash(smoke, s) for s in EVAL_SPLITS}
    monkeypatch.setitem(eval_packs.SCORED_SPLITS, "unpacked-g3-seed0", dict(here))
    assert compare_with_pack(smoke.root, "unpacked-g3-seed0") == []  # no pack, the same episodes
    monkeypatch.setitem(eval_packs.SCORED_SPLITS, "unpacked-g3-seed0", {**here, "viewpoint": "0" * 64})
    (line,) = compare_with_pack(smoke.root, "unpacked-g3-seed0")
    assert "'viewpoint' split generated here" in line and "committed leaderboard scored" in line
    assert compare_with_pack(smoke.root, "no-such-suite-g3-seed0") == []  # nothing to compare with


def test_the_served_suite_trains_on_what_was_generated_here_and_evaluates_on_the_committed_bytes(
        smoke_generated, tmp_path):
    from h2g_bench.synth.eval_packs import with_committed_eval_splits

    pack, here = Dataset(committed_pack(NAME)), Dataset(smoke_generated)
    served = Dataset(with_committed_eval_splits(smoke_generated, NAME, tmp_path / "served"), verify_hashes=True)
    for s in EVAL_SPLITS:
        assert served.split_hash(s) == pack.split_hash(s)
    for s in ("train", "val"):
        assert served.split_hash(s) == here.split_hash(s)
    if served.root != here.root:  # this platform generates other evaluation bytes: an overlay was written once
        stamp = (served.root / "dataset.json").stat().st_mtime_ns
        assert with_committed_eval_splits(smoke_generated, NAME, tmp_path / "served") == served.root
        assert (served.root / "dataset.json").stat().st_mtime_ns == stamp
    assert with_committed_eval_splits(committed_pack(NAME), NAME, tmp_path / "p") == committed_pack(NAME)


def test_by_default_a_suite_generated_here_is_evaluated_on_the_committed_splits(smoke_generated, capsys):
    """ensure_suite (the CLI's run) and gym.make's cached_suite serve the pack's evaluation bytes for an
    evaluation split and what was generated here for training; a difference is reported, not used."""
    from h2g_bench.make_env import cached_suite
    from h2g_bench.synth.suites import ensure_suite

    pack, here = Dataset(committed_pack(NAME)), Dataset(smoke_generated)
    differs = any(here.split_hash(s) != pack.split_hash(s) for s in EVAL_SPLITS)
    capsys.readouterr()
    for served in (ensure_suite("smoke", workers=1, progress=False, split="test"),
                   cached_suite("smoke", split="viewpoint")):
        ds = Dataset(served)
        assert all(ds.split_hash(s) == pack.split_hash(s) for s in EVAL_SPLITS)
        assert ds.split_hash("train") == here.split_hash("train")
        assert (served != smoke_generated) == differs
    err = capsys.readouterr().err
    assert ("evaluating on the committed split" in err) == differs
    assert ensure_suite("smoke", workers=1, progress=False) == smoke_generated  # training: the suite as generated
    assert ensure_suite("smoke", workers=1, progress=False, split="train") == smoke_generated



@pytest.mark.parametrize("revision", sorted(MINI_PACK_COUNTS))
def test_a_committed_mini_pack_is_a_test_set_with_tasks_that_need_the_task(revision):
    """Issue 19: the default suite's evaluation splits are committed (≤ 80 MB, hash-checked), every target
    lies at least twice the success radius from its start (a no-op cannot pass), at least 30 % of each
    evaluation split are vertical flips, the paper's subject, and the pairs are as similar as the paper's
    retained pairs (0.957 / 0.958 ± 0.003)."""
    from h2g_bench.metrics import SR_FRACTION, TABLE_WIDTH
    from h2g_bench.synth.stats import dataset_stats
    from h2g_bench.synth.suites import SUITES

    name = pack_name("mini", 0, revision)
    root = committed_pack(name)
    assert root is not None, f"no committed pack {name}"
    size = sum(f.stat().st_size for f in root.rglob("*") if f.is_file())
    assert size <= 80e6, size
    pack = Dataset(root, verify_hashes=True)
    spec = SUITES["mini"]
    planned = {"test": spec.test_cases, "hand-scale": 36, "viewpoint": 4 * spec.viewpoint_cases}
    counts = {s: len(pack.episode_ids(s)) for s in EVAL_SPLITS}
    assert counts == MINI_PACK_COUNTS[revision]
    assert all(counts[s] >= 0.95 * planned[s] for s in EVAL_SPLITS), (counts, planned)
    _, stats = dataset_stats(pack)
    for split in EVAL_SPLITS:
        assert stats["displacement_m"][split]["min"] >= 2 * SR_FRACTION * TABLE_WIDTH, split
        assert stats["displacement_m"][split]["within_radius"] == 0, split
        assert stats["motion_pct"][split].get("flip", 0.0) >= 30.0, (split, stats["motion_pct"][split])
    sim = stats["pair_similarity"]
    assert abs(sim["mean"] - 0.957) <= 0.003 and abs(sim["median"] - 0.958) <= 0.003, sim
    assert pack.meta["generator"]["revision"] == revision


def test_a_suite_built_here_copies_its_evaluation_units_from_the_pack_and_generates_only_training(tmp_path):
    """eval_from_pack: the test objects cost no CPU, the evaluation splits are the pack's bytes, and on the
    pack's own platform the dataset is the full generation's, hash for hash (the pack records it)."""
    from h2g_bench.numeric_platform import numeric_platform
    from h2g_bench.synth.suites import build_dataset

    ds = Dataset(build_dataset(tmp_path / "smoke", "smoke", workers=1, progress=False, revision=4))
    pack = Dataset(committed_pack(pack_name("smoke", 0, 4)))
    assert ds.meta["eval_from_pack"] == {"pack": "smoke-g4-seed0", "units": 3}
    for s in EVAL_SPLITS:
        assert ds.split_hash(s) == pack.split_hash(s), s
    records = {p.stem: json.loads(p.read_text()) for p in (ds.root / "units").glob("*.json")}
    assert {k for k, r in records.items() if r.get("from_pack")} == {f"test-{i:03d}" for i in range(3)}
    assert all(r["seconds"] > 0 for k, r in records.items() if not k.startswith("test-"))  # generated here
    if numeric_platform() == pack.meta["numeric_platform"]:
        assert ds.hash == pack.meta["source_content_hash"]
        assert ds.split_hash("train") == pack.meta["split_hashes"]["train"]


def test_a_pack_without_an_evaluation_objects_mesh_is_refused_naming_the_object(tmp_path):
    from h2g_bench.synth.suites import SUITES, plan_units, units_from_pack

    bad = tmp_path / "pack"
    shutil.copytree(committed_pack(pack_name("smoke", 0, 4)), bad)
    shutil.rmtree(bad / "objects" / "test-001")
    with pytest.raises(DatasetError, match="test-001"):
        units_from_pack(plan_units(SUITES["smoke"]), bad, tmp_path / "out")
    # a unit already recorded (a resumed build) is kept as it is, not overwritten from the pack
    out = tmp_path / "resumed"
    (out / "units").mkdir(parents=True)
    (out / "units" / "test-000.json").write_text('{"mine": true}')
    copied = units_from_pack(plan_units(SUITES["smoke"]), committed_pack(pack_name("smoke", 0, 4)), out)
    assert copied == ["test-001", "test-002"] and json.loads((out / "units" / "test-000.json").read_text()) == {"mine": True}


def test_data_generate_regenerate_eval_generates_the_evaluation_units_here(monkeypatch, tmp_path):
    import h2g_bench.synth.suites as suites
    from h2g_bench.cli import main

    seen = []

    def fake_build(root, *args, eval_from_pack=True, **kw):
        seen.append(eval_from_pack)
        (root / "dataset.json").parent.mkdir(parents=True, exist_ok=True)
        (root / "dataset.json").write_text(json.dumps({"counts": {}, "content_hash": "x"}))

    monkeypatch.setattr(suites, "build_dataset", fake_build)
    for flags in ([], ["--regenerate-eval"]):
        assert main(["data", "generate", "--suite", "smoke", "--out", str(tmp_path / "d"), "--quiet", *flags]) == 0
    assert seen == [True, False]


def test_regenerating_a_suite_built_from_the_pack_generates_its_evaluation_units_anew(tmp_path, monkeypatch):
    import h2g_bench.synth.suites as suites

    root = tmp_path / "suite"
    (root / "units").mkdir(parents=True)
    suites.units_from_pack(suites.plan_units(suites.SUITES["smoke"]), committed_pack(pack_name("smoke", 0, 4)), root)
    (root / "units" / "train-0000.json").write_text('{"generated": "here"}')
    seen = []

    def stop(units, root_, cfg, workers=1, on_record=None, eval_cfg=None):
        seen.append(sorted(p.stem for p in (root_ / "units").glob("*.json")))
        raise RuntimeError("stop")

    monkeypatch.setattr(suites, "run_units", stop)
    for flag in (True, False):
        with pytest.raises(RuntimeError, match="stop"):
            suites.build_dataset(root, "smoke", revision=4, progress=False, eval_from_pack=flag)
    # kept while the pack serves; with eval_from_pack=False only the units generated here remain to resume
    assert seen == [["test-000", "test-001", "test-002", "train-0000"], ["train-0000"]]


def test_full_is_served_by_minis_pack_because_its_evaluation_cases_are_minis(tmp_path, monkeypatch):
    """full and mini plan the same 40 evaluation objects with the same slots and seeds, so full needs no
    pack of its own: its evaluation splits come from mini's, and only its training objects are generated."""
    from h2g_bench.synth.suites import EVAL_SPLITS as SPLITS
    from h2g_bench.synth.suites import SUITES, eval_dataset, plan_units

    def evaluation(suite):
        return [u for u in plan_units(SUITES[suite]) if all(s.split in SPLITS for s in u.slots)]

    assert evaluation("full") == evaluation("mini") and len(evaluation("full")) == 40
    assert pack_name("full", 0, 4) == pack_name("mini", 0, 4) == "mini-g4-seed0"
    monkeypatch.setenv("H2G_BENCH_CACHE", str(tmp_path))  # full is not generated here
    assert eval_dataset("full", 0, 4, "test") == committed_pack("mini-g4-seed0")
    assert eval_dataset("full", 0, 4, "train") is None
