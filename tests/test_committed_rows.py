"""The committed result rows are what today's code computes on the data they name (issue 18).

The rows score the default suite's committed evaluation pack (``data/eval/mini-g5-seed0``, on every
machine, CI's fresh clone included): every row's ``episode_sha256`` is the pack's file, and the rows of
two of its objects (:data:`SAMPLE_OBJECTS`, episodes in all three evaluation splits) are re-executed.
"""

from pathlib import Path

import pytest
from committed_runs import pending
from platform_goldens import expect_exact

from h2g_bench.data.io import Dataset
from h2g_bench.run_files import read_rows
from h2g_bench.runner import CIRCUMSTANCE_FIELDS, RunSpec, run
from h2g_bench.synth.eval_packs import committed_pack
from h2g_bench.synth.suites import pack_name

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "leaderboard" / "runs" / "mini"
SAMPLE_OBJECTS = ("test-009", "test-037")
# The pack is a dataset of its own (its dataset_hash differs from mini's); everything else of a row
# must be reproduced, apart from where and when it was computed.
NOT_COMPARED = (*CIRCUMSTANCE_FIELDS, "dataset_hash")


@pytest.fixture(scope="module")
def sample() -> Dataset:
    return Dataset(committed_pack(pack_name("mini")), verify_hashes=True)


def _committed(name: str) -> dict[str, dict]:
    return {r["episode_id"]: r for r in read_rows(RUNS / name)}


def test_every_committed_row_scored_exactly_the_committed_evaluation_files(sample):
    files = sorted(RUNS.glob("*.jsonl"))  # every evaluation seed's rows
    assert files
    for f in files:
        rows = read_rows(f)
        assert rows, f.name
        for r in rows:
            assert r["episode_sha256"] == sample.rows[r["episode_id"]]["sha256"], (f.name, r["episode_id"])
            assert r["split"] == sample.rows[r["episode_id"]]["split"]
        split = rows[0]["split"]
        assert {r["episode_id"] for r in rows} == set(sample.episode_ids(split, include_flagged=False)), f.name
        assert any(r["object_id"] in SAMPLE_OBJECTS for r in rows), f"{f.name}: the re-executed sample is absent"


def test_no_committed_row_that_never_executed_counts_as_a_success():
    for f in sorted(RUNS.glob("*.jsonl")):
        bad = [r["episode_id"] for r in read_rows(f) if r["status"] not in ("ok", "ik_failure") and r["success"]]
        assert not bad, (f.name, bad)


def _rerun(sample, tmp_path, method, split, label="", settings=None):
    eps = [e for e in sample.episode_ids(split) if sample.rows[e]["object_id"] in SAMPLE_OBJECTS]
    spec = RunSpec(method=method, suite="mini", split=split, dataset_root=str(sample.root), label=label,
                   method_kwargs=settings or {})
    _, rows = run(spec, episodes=eps, out=tmp_path, workers=2, progress=False)
    return {r["episode_id"]: r for r in rows}


IDENTITY = ("key", "checkpoint_hash", "episode_sha256", "privileged", "settings", "episode_seed", "status")


def _same_identity(fresh: dict[str, dict], committed: dict[str, dict]) -> None:
    """What every platform agrees on: which episodes were scored, as which run, and how each ended."""
    assert sorted(fresh) == sorted(committed)
    for eid, row in fresh.items():
        for k in IDENTITY:
            assert row[k] == committed[eid][k], (eid, k)


def _same(fresh: dict[str, dict], name: str) -> None:
    """Every compared field bit for bit, against the committed rows or this platform's recording of them
    (platform_goldens): on an AVX2-only EPYC, retarget's IK restarts took another branch on test-037-02
    (49 of 83 plan steps failed instead of 14 of 14) and the oracle's TOPA moved by up to 0.05°."""
    committed = _committed(name)
    got = {eid: {k: v for k, v in row.items() if k not in NOT_COMPARED} for eid, row in fresh.items()}
    want = {eid: {k: v for k, v in committed[eid].items() if k not in NOT_COMPARED} for eid in fresh}
    where = {row.get("numeric_platform") for row in committed.values()}
    expect_exact(f"rows:{name}", got, want, RUNS / name, weak=_same_identity,
                 committed_platform=where.pop() if len(where) == 1 else None)


@pytest.mark.parametrize("method", ["oracle", "retarget", "computed"])
def test_non_learned_methods_reproduce_their_committed_rows(sample, tmp_path, method):
    _same(_rerun(sample, tmp_path, method, "test"), f"{method}__test__seed0.jsonl")


@pytest.mark.parametrize("split", ["hand-scale", "viewpoint"])
def test_the_oracle_reproduces_its_committed_generalisation_rows(sample, tmp_path, split):
    _same(_rerun(sample, tmp_path, "oracle", split), f"oracle__{split}__seed0.jsonl")


def _same_plans(fresh: dict[str, dict], committed: dict[str, dict]) -> None:
    """A learned method's rows: the same run identity and the same planned grasp, to float32 noise.

    The network's output moves by ~1e-5° between CPU kernel families (measured on this fixture against
    the committed rows, 1 or 2 torch threads alike: |ΔGOA| ≤ 1e-5° on 17 of 18 plans, 0.197° on one
    DDIM plan whose position optimisation took another branch). Contact physics amplifies such noise —
    the same measurement flipped the success of test-037-01 under both samplers — so executed metrics
    are bit-reproducible only on the machine type that computed them; the plan is what is checked.
    """
    diffs = []
    for eid, row in fresh.items():
        want = committed[eid]
        for k in ("key", "checkpoint_hash", "episode_sha256", "privileged", "settings", "episode_seed"):
            assert row[k] == want[k], (eid, k)
        diffs.append(abs(row["goa_deg"] - want["goa_deg"]))
    assert max(diffs) < 0.5 and sorted(diffs)[len(diffs) // 2] < 1e-4, diffs


@pytest.mark.slow  # ~60 s of DDPM-500 and DDIM-50 sampling
def test_the_shipped_cosmoh2g_reproduces_its_committed_plans(sample, tmp_path):
    _same_plans(_rerun(sample, tmp_path, "cosmoh2g", "test"), _committed("cosmoh2g__test__seed0.jsonl"))
    if pending("cosmoh2g-ddim50"):
        pytest.skip("cosmoh2g-ddim50's revision-4 rows are not committed yet (tests/committed_runs.py)")
    ddim = _rerun(sample, tmp_path, "cosmoh2g", "test", label="cosmoh2g-ddim50",
                  settings={"sampler": "ddim", "sample_steps": 50})
    _same_plans(ddim, _committed("cosmoh2g-ddim50__test__seed0.jsonl"))
