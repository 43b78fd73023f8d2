"""Adversarial checks of the harness (issue 18): no way to earn a score without doing the task, no fault
that hangs or silently corrupts a run, no stale or mixed rows in the results."""

import json
import re
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from h2g_bench.data.io import Dataset, dataset_hash, load_episode, save_episode, write_manifest
from h2g_bench.leaderboard import aggregate, load_rows, render_tables, write_leaderboard
from h2g_bench.metrics import SR_FRACTION, TABLE_WIDTH
from h2g_bench.run_files import RunFileError, RunLockedError, append_row, read_rows, run_lock
from h2g_bench.runner import RunSpec, run, run_file

sys.path.insert(0, str(Path(__file__).parent))


def _spec(ds, method, **kw):
    return RunSpec(method=method, suite="smoke", split="test", seed=0, dataset_root=str(ds.root), **kw)


@pytest.fixture
def smoke_copy(smoke, tmp_path):
    """A private copy of smoke that a test may edit (its meshes' collision cache stays shared)."""
    root = tmp_path / "smoke"
    shutil.copytree(smoke.root, root, ignore=shutil.ignore_patterns("units"))
    return root


def _rewrite_episode(root: Path, episode_id: str, edit) -> None:
    """Edit one episode and keep the dataset consistent (manifest hash and content hash updated)."""
    ds = Dataset(root)
    ep = ds.load(episode_id)
    edit(ep)
    sha = save_episode(ep, ds.episode_path(episode_id))
    rows = [dict(r, sha256=sha) if r["episode_id"] == episode_id else r for r in ds.rows.values()]
    write_manifest(root / "manifest.csv", rows)
    meta = json.loads((root / "dataset.json").read_text())
    meta["content_hash"] = dataset_hash(root)
    (root / "dataset.json").write_text(json.dumps(meta))


# ----------------------------------------------------------------------------- failures fail
@pytest.mark.parametrize("method, status", [("faulty_methods:Raises", "method_error"),
                                            ("faulty_methods:CallsSysExit", "method_error")])
def test_a_method_that_fails_scores_zero_even_where_the_object_starts_on_its_target(smoke_copy, tmp_path,
                                                                                    method, status):
    def target_at_start(ep):  # the true target (revision 4's truth/, the Demo's pose before) and the tracked one
        ep.arrays["object_pose_end"] = ep.arrays["object_pose_start"].copy()
        if "object_pose_end" in ep.truth:
            ep.truth["object_pose_end"] = ep.start_pose.copy()

    _rewrite_episode(smoke_copy, "test-000-00", target_at_start)
    ds = Dataset(smoke_copy)
    _, rows = run(_spec(ds, method), episodes=["test-000-00"], out=tmp_path / "runs", progress=False)
    (row,) = rows
    assert row["status"] == status
    assert row["position_error_m"] < SR_FRACTION * TABLE_WIDTH  # the object rests inside the success radius...
    assert row["success"] is False and row["ts"] == 0.0  # ...and yet a plan that never ran is a failure


# ----------------------------------------------------------------------------- doing nothing
def _start_to_target(ds, eid):
    ep = ds.load(eid)
    return float(np.linalg.norm(ep.target_pose[:3, 3] - ep.start_pose[:3, 3]))


def test_noop_never_touches_the_object_and_passes_exactly_the_targets_inside_the_radius(smoke, tmp_path):
    """The floor row: ``noop``'s successes are the episodes whose target already lies within the success
    radius of the start (revision 3 had such targets: issue 19; revision 4 has none), and nothing else."""
    from h2g_bench.registry import get_method_class, is_privileged

    cls = get_method_class("noop")
    assert not cls.learned and not is_privileged(cls)
    eids = smoke.episode_ids("test")
    _, rows = run(_spec(smoke, "noop"), episodes=eids, out=tmp_path, progress=False)
    for row in rows:
        d0 = _start_to_target(smoke, row["episode_id"])
        assert row["status"] == "ok", row["error"]
        assert row["position_error_m"] == pytest.approx(d0, abs=0.005), row["episode_id"]  # never moved
        assert row["success"] is (d0 <= SR_FRACTION * TABLE_WIDTH), row["episode_id"]


@pytest.mark.slow
def test_on_revision_4_no_evaluation_target_is_near_its_start_and_noop_scores_zero(tmp_path):
    """Revision 4's tasks need the task: every evaluation target at least twice the success radius from
    the start, and an arm that never moves fails every case of the three evaluation splits."""
    from h2g_bench.synth.suites import EVAL_SPLITS, ensure_suite

    ds = Dataset(ensure_suite("smoke", workers=1, progress=False, revision=4))
    radius = SR_FRACTION * TABLE_WIDTH
    for split in EVAL_SPLITS:
        eids = ds.episode_ids(split)
        assert eids, split
        assert min(_start_to_target(ds, e) for e in eids) >= 2 * radius, split
        _, rows = run(RunSpec(method="noop", suite="smoke", split=split, seed=0, dataset_root=str(ds.root)),
                      episodes=eids, out=tmp_path / split, workers=2, progress=False)
        assert len(rows) == len(eids) and not any(r["success"] for r in rows), split
        assert {r["status"] for r in rows} == {"ok"}, split


def test_a_timed_out_execution_is_a_failure_scored_where_it_stopped(smoke, tmp_path, monkeypatch):
    """The oracle's plan on a slowed-down simulator (in-process, so the test can slow it): the limit falls
    mid-execution; the row is a timeout, never a success, and scores the object where it was left."""
    from h2g_bench.envs.place import PlaceEnv

    real_step = PlaceEnv.step
    reached = {}

    def slow_step(self, action):
        time.sleep(0.02)
        out = real_step(self, action)
        reached["pose"], reached["steps"] = self.sim.object_pose().copy(), self._steps
        return out

    monkeypatch.setattr(PlaceEnv, "step", slow_step)
    _, rows = run(_spec(smoke, "oracle", timeout_s=2.0), episodes=["test-000-00"], out=tmp_path, executor="inline",
                  progress=False)
    (row,) = rows
    assert row["status"] == "timeout" and row["success"] is False
    assert 10 < reached["steps"] < 200 and row["total_s"] < 2.0 + 1.0
    target = smoke.load("test-000-00").target_pose
    assert row["position_error_m"] == pytest.approx(float(np.linalg.norm(reached["pose"][:3, 3] - target[:3, 3])),
                                                    abs=1e-9)


def test_a_retry_loop_catching_exception_is_still_stopped_at_the_timeout(smoke, tmp_path):
    t0 = time.monotonic()
    _, rows = run(_spec(smoke, "faulty_methods:SwallowsExceptions", timeout_s=2.0), episodes=["test-000-00"],
                  out=tmp_path, progress=False)
    assert rows[0]["status"] == "timeout" and rows[0]["success"] is False
    assert rows[0]["total_s"] < 2.0 + 1.5
    assert time.monotonic() - t0 < 60  # the method alone would run 60 s


@pytest.mark.parametrize("workers", [1, 2])
def test_a_worker_that_dies_costs_one_crashed_row_and_the_run_finishes(smoke, tmp_path, workers):
    eps = smoke.episode_ids("test")
    _, rows = run(_spec(smoke, "faulty_methods:ExitsProcess"), episodes=eps, out=tmp_path, workers=workers,
                  progress=False)
    by = {r["episode_id"]: r for r in rows}
    assert sorted(by) == eps
    assert by["test-000-01"]["status"] == "crashed" and "exit code 3" in by["test-000-01"]["error"]
    assert by["test-000-01"]["success"] is False
    assert {r["status"] for e, r in by.items() if e != "test-000-01"} == {"method_error"}


def test_the_pool_kills_a_task_that_ignores_every_exception():
    """The last line of defence: a task that swallows even BaseException is SIGKILLed at its hard limit."""
    from h2g_bench.process_pool import run_isolated

    t0 = time.monotonic()
    out = list(run_isolated(_stubborn, [0, 1], workers=1, hard_limit_s=1.0,
                            on_failure=lambda task, status, msg, info: (task, status, info)))
    assert sorted(out) == [(0, "timeout", "began"), (1, "done")]
    assert time.monotonic() - t0 < 30


def test_the_pool_keeps_each_affinity_group_on_one_worker():
    """The runner groups episodes by object so that one worker compiles each object's scene: with two
    workers and six groups of four tasks, only the last group left can be shared (work stealing)."""
    from h2g_bench.process_pool import run_isolated

    tasks = [(g, k) for g in range(6) for k in range(4)]
    out = list(run_isolated(_where, tasks, workers=2, hard_limit_s=30.0, affinity=lambda t: t[0],
                            on_failure=lambda task, status, msg, info: pytest.fail(msg)))
    assert sorted(t for t, _pid in out) == tasks
    pairs = {(t[0], pid) for t, pid in out}
    assert len({pid for _g, pid in pairs}) == 2 and len(pairs) <= 6 + 1, sorted(pairs)


def test_the_pool_recycles_a_worker_after_its_tasks_and_reaps_every_one_it_retired():
    """A worker is replaced after ``max_tasks_per_worker`` tasks (bounding leaks) without losing or
    repeating a task, and none of the retired workers outlives the pool."""
    import multiprocessing as mp

    from h2g_bench.process_pool import run_isolated

    tasks = [(0, k) for k in range(7)]
    out = list(run_isolated(_where, tasks, workers=1, hard_limit_s=30.0, max_tasks_per_worker=3,
                            on_failure=lambda task, status, msg, info: pytest.fail(msg)))
    assert sorted(t for t, _pid in out) == tasks
    by_pid: dict[int, int] = {}
    for _t, pid in out:
        by_pid[pid] = by_pid.get(pid, 0) + 1
    assert sorted(by_pid.values()) == [1, 3, 3]
    assert not mp.active_children()


def _torch_threads(task, begin):
    begin(None)
    import sys

    before = "torch" in sys.modules
    import torch

    return before, torch.get_num_threads()


def test_a_worker_loads_torch_only_for_a_method_that_needs_it_and_then_with_one_thread():
    """The initialiser does not import torch (a worker of the oracle or noop would pay ~2 s for it); a
    method that imports it later gets one intra-op thread, as the workers are the parallelism."""
    from h2g_bench.process_pool import run_isolated, single_threaded

    out = list(run_isolated(_torch_threads, [0], workers=1, hard_limit_s=60.0, initializer=single_threaded,
                            on_failure=lambda task, status, msg, info: pytest.fail(msg)))
    assert out == [(False, 1)]


def _where(task, begin):
    import os

    begin(None)
    time.sleep(0.05)
    return task, os.getpid()


def _stubborn(task, begin):
    begin("began")
    if task == 0:
        while True:
            try:
                time.sleep(0.05)
            except BaseException:  # noqa: BLE001, S110
                pass
    return (task, "done")


# ----------------------------------------------------------------------------- bad files
def test_a_corrupt_episode_file_becomes_a_data_error_row_and_the_run_finishes(smoke_copy, tmp_path):
    ds = Dataset(smoke_copy)
    eps = ds.episode_ids("test")
    bad = ds.episode_path("test-001-00")
    data = bytearray(bad.read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = b"\x00" * 64  # a corrupt deflate stream inside the zip
    bad.write_bytes(bytes(data))
    _, rows = run(_spec(ds, "oracle"), episodes=eps, out=tmp_path / "runs", workers=2, progress=False)
    by = {r["episode_id"]: r for r in rows}
    assert sorted(by) == eps
    assert by["test-001-00"]["status"] == "data_error" and by["test-001-00"]["success"] is False
    assert str(bad) in by["test-001-00"]["error"] and "differs from manifest.csv" in by["test-001-00"]["error"]
    assert ds.rows["test-001-00"]["sha256"] in by["test-001-00"]["error"]  # both hashes named
    assert all(r["status"] == "ok" and r["success"] for e, r in by.items() if e != "test-001-00")


def test_an_unreadable_npz_is_a_dataset_error_naming_the_file(smoke, tmp_path):
    """zlib / numpy header errors come out as DatasetError with the file (and member) named."""
    from h2g_bench.data.schema import DatasetError

    data = bytearray(smoke.episode_path("test-000-00").read_bytes())
    data[len(data) // 2: len(data) // 2 + 64] = b"\x00" * 64
    path = tmp_path / "bad.npz"
    path.write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="bad.npz.*not a readable .npz"):
        load_episode(path)


def test_resume_recomputes_a_row_whose_episode_file_changed_under_its_manifest(smoke_copy, tmp_path):
    ds = Dataset(smoke_copy)
    eps = ds.episode_ids("test")[:2]
    spec = _spec(ds, "oracle")
    path, first = run(spec, episodes=eps, out=tmp_path / "runs", progress=False)
    assert all(r["status"] == "ok" for r in first)
    f = ds.episode_path(eps[1])
    ep = load_episode(f)
    ep.arrays["object_pose_end"][0, 3] += 0.05  # a silent edit: the manifest still has the old hash
    save_episode(ep, f)
    _, resumed = run(spec, episodes=eps, out=tmp_path / "runs", resume=True, progress=False)
    by = {r["episode_id"]: r for r in resumed}
    assert by[eps[0]] == next(r for r in first if r["episode_id"] == eps[0])  # untouched row kept as it was
    assert by[eps[1]]["status"] == "data_error"  # recomputed, and refused: the file is not the manifest's
    assert [r["episode_id"] for r in read_rows(path.with_name(path.name + ".stale"))] == [eps[1]]


# ----------------------------------------------------------------------------- privileged access
def test_a_plug_in_declaring_needs_episode_is_marked_privileged_in_rows_and_tables(smoke, tmp_path):
    _, rows = run(_spec(smoke, "faulty_methods:Replay", label="replay"), episodes=smoke.episode_ids("test")[:1],
                  out=tmp_path / "runs", progress=False)
    assert rows[0]["privileged"] is True and rows[0]["success"]
    _, rows = run(_spec(smoke, "faulty_methods:Raises"), episodes=smoke.episode_ids("test")[:1],
                  out=tmp_path / "runs", progress=False)
    assert rows[0]["privileged"] is False
    agg = aggregate(load_rows(tmp_path / "runs"))
    assert dict(zip(agg["method"], agg["privileged"])) == {"replay": True, "faulty_methods:Raises": False}


def test_only_the_oracle_ships_privileged():
    from h2g_bench.registry import available_methods, get_method_class, is_privileged

    # the upper bound and its closed-loop twin, both reading the paired gripper trajectory
    assert [m for m in available_methods() if is_privileged(get_method_class(m))] == ["oracle", "oracle-tracker"]


def test_privileged_methods_are_marked_in_every_table():
    rows = [{"key": f"{m}|{i}", "method": m, "suite": "mini", "split": "test", "episode_id": f"e{i}", "seed": 0,
             "checkpoint_hash": "", "status": "ok", "success": True, "goa_deg": 1.0, "ts": 0.9, "topa_deg": 2.0,
             "motion": "flip", "privileged": m == "oracle"} for m in ("oracle", "cosmoh2g") for i in range(3)]
    md, tex = render_tables(aggregate(pd.DataFrame(rows)), "mini")
    assert "| Oracle (paired UMI replay; upper bound) † |" in md and "| CosmoH2G | 3 |" in md
    motion = md.split("## By demonstrated motion")[1]
    assert "| Oracle (paired UMI replay; upper bound) † |" in motion
    assert "privileged" in md.split("## Table 2")[1].split("##")[0].lower()
    assert "$\\dagger$" in tex


def test_a_method_cannot_edit_the_episode_it_is_scored_on(smoke, tmp_path):
    _, rows = run(_spec(smoke, "faulty_methods:EditsTheDemo"), episodes=["test-000-00"], out=tmp_path,
                  progress=False)
    assert rows[0]["status"] == "method_error" and "read-only" in rows[0]["error"]
    from h2g_bench.envs.place import PlaceEnv

    env = PlaceEnv(dataset=smoke)
    _, info = env.reset(seed=0, options={"episode": "test-000-00"})
    demo = info["demo"]
    target = env._episode.target_pose
    assert not demo.arrays["object_pose_end"].flags.writeable
    assert not np.shares_memory(demo.arrays["object_pose_end"], target)
    assert not hasattr(env, "episode")  # the scored episode is not a public attribute


# ----------------------------------------------------------------------------- rows that must not mix
def test_rows_set_aside_on_resume_never_reach_the_leaderboard(smoke, tmp_path):
    """Retrain + --resume: the old weights' rows are kept aside, and n stays the split size."""
    eps = smoke.episode_ids("test")[:3]
    spec = _spec(smoke, "oracle")
    path, _ = run(spec, episodes=eps, out=tmp_path / "runs", progress=False)
    rows = read_rows(path)
    path.write_text("".join(json.dumps(dict(r, checkpoint_hash="old-weights")) + "\n" for r in rows))
    (path.parent / "legacy__test__seed0.stale.jsonl").write_text(json.dumps(dict(rows[0], method="legacy")) + "\n")
    run(spec, episodes=eps, out=tmp_path / "runs", resume=True, progress=False, checkpoint_hash="")
    df = load_rows(tmp_path / "runs")
    assert len(df) == 3 and set(df["checkpoint_hash"]) == {""}
    assert len(read_rows(path.with_name(path.name + ".stale"))) == 3
    written = write_leaderboard(tmp_path / "runs", tmp_path / "lb", plots=False)
    csv = pd.read_csv(written["csv"])
    assert int(csv[(csv["method"] == "oracle") & (csv["group"] == "all")]["n"].iloc[0]) == 3
    assert "legacy" not in set(csv["method"])


def _row(method="m", ck="c1", seed=0, i=0, success=True, status="ok"):
    return {"key": f"{method}|{ck}|mini|test|e{i}|{seed}", "method": method, "suite": "mini", "split": "test",
            "episode_id": f"e{i}", "seed": seed, "checkpoint_hash": ck, "status": status, "success": success,
            "goa_deg": 1.0, "ts": 0.5, "topa_deg": 3.0, "privileged": False}


def test_rows_of_other_checkpoints_or_seeds_are_not_pooled():
    rows = ([_row(ck="c1", i=i) for i in range(4)] + [_row(ck="c2", i=i, success=False) for i in range(2)]
            + [_row(ck="c1", seed=1, i=i, success=False) for i in range(4)])
    agg = aggregate(pd.DataFrame(rows))
    allrows = agg[agg["group"] == "all"].set_index(["checkpoint_hash", "seed"])
    assert allrows.loc[("c1", 0), "n"] == 4 and allrows.loc[("c1", 0), "SR_pct"] == 100.0
    assert allrows.loc[("c2", 0), "n"] == 2 and allrows.loc[("c2", 0), "SR_pct"] == 0.0
    assert allrows.loc[("c1", 1), "n"] == 4
    assert set(allrows["variants"]) == {3}  # every row says that three (checkpoint, seed) sets exist


def test_n_error_counts_failed_runs_not_ik_failures_that_succeeded():
    rows = [_row(i=0), _row(i=1, status="ik_failure", success=True), _row(i=2, status="method_error", success=False),
            _row(i=3, status="crashed", success=False)]
    row = aggregate(pd.DataFrame(rows)).iloc[0]
    assert (row["n"], row["n_ok"], row["n_error"]) == (4, 1, 2)


def test_inference_settings_are_declared_checked_and_recorded(smoke, tmp_path):
    from h2g_bench.registry import SettingsError, make_method

    with pytest.raises(SettingsError, match="n_frames is not an inference-time setting of 'cosmoh2g'"):
        make_method("cosmoh2g", n_frames=4)
    make_method("cosmoh2g", sampler="ddim", sample_steps=50)  # declared: accepted
    spec = _spec(smoke, "cosmoh2g", method_kwargs={"sampler": "ddim", "sample_steps": 50}, label="cosmoh2g-ddim50")
    key = spec.key("e", "")
    assert key.endswith('|{"sample_steps":50,"sampler":"ddim"}') and key != _spec(smoke, "cosmoh2g").key("e", "")


def test_resume_under_a_label_recomputes_rows_made_with_other_settings(smoke, tmp_path):
    eps = smoke.episode_ids("test")[:1]
    a = _spec(smoke, "faulty_methods:Raises", label="x", method_kwargs={})
    path, rows = run(a, episodes=eps, out=tmp_path, progress=False)
    assert rows[0]["settings"] == {}
    path.write_text(json.dumps(dict(rows[0], settings={"sampler": "ddim"})) + "\n")
    _, resumed = run(a, episodes=eps, out=tmp_path, resume=True, progress=False)
    assert resumed[0]["settings"] == {} and len(read_rows(path.with_name(path.name + ".stale"))) == 1


def test_run_on_a_dataset_folder_labels_rows_with_that_datasets_suite(smoke_copy, tmp_path, capsys):
    from h2g_bench.cli import main

    meta = json.loads((smoke_copy / "dataset.json").read_text())
    meta["suite"] = "my-lab"
    (smoke_copy / "dataset.json").write_text(json.dumps(meta))
    rc = main(["run", "--method", "faulty_methods:Raises", "--dataset", str(smoke_copy), "--split", "test",
               "--limit", "1", "--out", str(tmp_path / "runs"), "--quiet", "--workers", "1"])
    assert rc == 0
    (f,) = list((tmp_path / "runs").rglob("*.jsonl"))
    assert f.parent.name == "my-lab" and read_rows(f)[0]["suite"] == "my-lab"


# ----------------------------------------------------------------------------- run files
def test_a_second_run_on_a_locked_run_file_is_refused(smoke, tmp_path):
    spec = _spec(smoke, "faulty_methods:Raises")
    path = run_file(tmp_path, spec)
    path.parent.mkdir(parents=True)
    with run_lock(path), pytest.raises(RunLockedError, match="being written by another h2g-bench run"):
        run(spec, episodes=smoke.episode_ids("test")[:1], out=tmp_path, progress=False)
    assert not path.exists() or read_rows(path) == []


def test_a_short_write_leaves_no_half_row(tmp_path, monkeypatch):
    import os as _os

    path = tmp_path / "r.jsonl"
    append_row(path, {"a": 1})
    before = path.read_bytes()
    real_write = _os.write
    calls = []

    def disk_fills_up(fd, data):  # 5 bytes go out, then the disk is full
        calls.append(len(data))
        return real_write(fd, data[:5]) if len(calls) == 1 else 0

    monkeypatch.setattr("h2g_bench.run_files.os.write", disk_fills_up)
    with pytest.raises(OSError, match="wrote 5 of"):
        append_row(path, {"a": 2, "b": "x" * 100})
    assert path.read_bytes() == before


@pytest.mark.parametrize("bad, message", [(b'{"key": "a"\n', "not valid JSON"),
                                          (b"null\n", "a row must be a JSON object, got NoneType"),
                                          (b"[1, 2]\n", "a row must be a JSON object, got list"),
                                          (b'{"key": "\xff"}\n', "invalid UTF-8")])
def test_a_bad_line_in_a_run_file_is_reported_with_its_line_number(tmp_path, bad, message):
    path = tmp_path / "mini" / "m__test__seed0.jsonl"
    path.parent.mkdir()
    path.write_bytes(b'{"key": "a", "episode_id": "e"}\n' + bad + b'{"key": "b", "episode_id": "f"}\n')
    with pytest.raises(RunFileError, match=re.escape(f"{path}:2: {message}")):
        read_rows(path)
    with pytest.raises(RunFileError, match=re.escape(f"{path}:2: ")):
        load_rows(tmp_path)  # the leaderboard refuses too, naming file and line


def test_a_torn_last_line_is_still_dropped(tmp_path):
    path = tmp_path / "r.jsonl"
    path.write_bytes(b'{"key": "a"}\n{"key": "b", "episo')
    assert read_rows(path) == [{"key": "a"}]


def test_cli_errors_name_the_problem_and_exit_non_zero(smoke, tmp_path, capsys):
    from h2g_bench.cli import main

    blocker = tmp_path / "file"
    blocker.write_text("")
    rc = main(["run", "--method", "faulty_methods:Raises", "--dataset", str(smoke.root), "--limit", "1",
               "--out", str(blocker / "runs"), "--quiet"])
    err = capsys.readouterr().err
    assert rc != 0 and err.startswith("h2g-bench: error: ") and str(blocker) in err and "Traceback" not in err
