import json
import sys
from pathlib import Path

import pandas as pd
import pytest

from h2g_bench.leaderboard import aggregate, render_tables, write_leaderboard
from h2g_bench.runner import RunExistsError, RunSpec, comparable, read_rows, run

sys.path.insert(0, str(Path(__file__).parent))


def _spec(smoke, method, **kw):
    return RunSpec(method=method, suite="smoke", split="test", seed=0, dataset_root=str(smoke.root), **kw)


def test_fault_injection_every_failure_becomes_a_row(smoke, tmp_path):
    eps = smoke.episode_ids("test")
    path, rows = run(_spec(smoke, "faulty_methods:Faulty", timeout_s=2.0), episodes=eps, out=tmp_path,
                     progress=False)
    assert len(rows) == len(eps) == len(read_rows(path))
    by = {r["episode_id"]: r for r in rows}
    statuses = {r["status"] for r in rows}
    assert statuses <= {"method_error", "timeout"} and "method_error" in statuses
    for r in rows:
        assert r["success"] in (True, False) and r["topa_deg"] is not None  # scored as "object not moved"
        assert r["ts"] == 0.0
        if r["status"] == "method_error":
            assert any(s in r["error"] for s in ("boom", "non-finite", "empty"))
    assert any(r["status"] == "timeout" for r in by.values()) or len(eps) < 3


def test_one_and_two_workers_give_identical_rows(smoke, tmp_path):
    eps = smoke.episode_ids("test")
    _, a = run(_spec(smoke, "oracle"), episodes=eps, out=tmp_path / "a", workers=1, progress=False)
    _, b = run(_spec(smoke, "oracle"), episodes=eps, out=tmp_path / "b", workers=2, progress=False)
    key = lambda r: r["episode_id"]  # noqa: E731
    assert [comparable(r) for r in sorted(a, key=key)] == [comparable(r) for r in sorted(b, key=key)]
    assert all(r["status"] == "ok" and r["success"] for r in a)
    # the set-up time is split: the executor's arm choice apart from the env's reset
    for r in a:
        parts = [r[k] for k in ("plan_s", "arm_s", "reset_s", "sim_s", "score_s")]
        assert all(v >= 0 for v in parts) and r["arm_s"] > 0 and sum(parts) <= r["total_s"] + 1e-3


def test_comparable_ignores_when_and_at_which_commit_a_row_was_computed():
    row = {"episode_id": "e", "success": True, "ts": 0.9, "git_commit": "abc", "plan_s": 1.0, "finished_at": "t"}
    later = {**row, "git_commit": "def+dirty", "plan_s": 2.5, "finished_at": "u"}
    assert comparable(row) == comparable(later) == {"episode_id": "e", "success": True, "ts": 0.9}
    assert comparable(row) != comparable({**row, "ts": 0.8})


def test_killed_run_resumes_to_the_same_rows(smoke, tmp_path):
    eps = smoke.episode_ids("test")
    spec = _spec(smoke, "faulty_methods:Replay")
    _, full = run(spec, episodes=eps, out=tmp_path / "full", progress=False)

    class Kill(Exception):
        pass

    count = {"n": 0}

    def die(_row):
        count["n"] += 1
        if count["n"] == 2:
            raise Kill()

    with pytest.raises(Kill):
        run(spec, episodes=eps, out=tmp_path / "part", progress=False, on_row=die)
    part_file = next((tmp_path / "part").rglob("*.jsonl"))
    with open(part_file, "a") as f:
        f.write('{"key": "torn')  # a writer killed mid-line
    with pytest.raises(RunExistsError):
        run(spec, episodes=eps, out=tmp_path / "part", progress=False)
    _, resumed = run(spec, episodes=eps, out=tmp_path / "part", resume=True, progress=False)
    key = lambda r: r["episode_id"]  # noqa: E731
    assert [comparable(r) for r in sorted(resumed, key=key)] == [comparable(r) for r in sorted(full, key=key)]
    assert len(read_rows(part_file)) == len(eps)  # nothing duplicated, torn line gone


def test_resume_recomputes_rows_of_changed_episodes_or_other_weights(smoke, tmp_path):
    eps = smoke.episode_ids("test")[:3]
    spec = _spec(smoke, "oracle")
    path, full = run(spec, episodes=eps, out=tmp_path, progress=False)
    assert [r["episode_sha256"] for r in full] == [smoke.rows[r["episode_id"]]["sha256"] for r in full]
    rows = read_rows(path)
    rows[0]["episode_sha256"] = "0" * 64  # scored on an earlier version of that episode
    rows[1]["checkpoint_hash"] = "deadbeef"  # scored by other weights
    rows[1]["success"] = rows[0]["success"] = "from before"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    _, resumed = run(spec, episodes=eps, out=tmp_path, resume=True, progress=False, checkpoint_hash="")
    key = lambda r: r["episode_id"]  # noqa: E731
    assert [comparable(r) for r in sorted(resumed, key=key)] == [comparable(r) for r in sorted(full, key=key)]
    assert len(read_rows(path)) == 3
    set_aside = read_rows(path.with_name(path.name + ".stale"))  # kept, not deleted
    assert sorted(r["episode_id"] for r in set_aside) == sorted(r["episode_id"] for r in rows[:2])


def test_rows_record_the_demonstrated_motion_and_resume_adds_it_to_older_rows(smoke, tmp_path):
    eps = smoke.episode_ids("test")[:2]
    spec = _spec(smoke, "oracle")
    path, full = run(spec, episodes=eps, out=tmp_path, progress=False)
    for r in full:
        extra = smoke.load(r["episode_id"]).extra
        assert r["motion"] == extra["motion"] in ("flip", "in_plane", "transfer")
        assert r["rotation_deg"] == pytest.approx(extra["rotation_deg"])
    older = [{k: v for k, v in r.items() if k not in ("motion", "rotation_deg")} | {"plan_s": 123.0} for r in full]
    path.write_text("".join(json.dumps(r) + "\n" for r in older))  # rows from before the fields existed
    _, resumed = run(spec, episodes=eps, out=tmp_path, resume=True, progress=False)
    key = lambda r: r["episode_id"]  # noqa: E731
    assert [comparable(r) for r in sorted(resumed, key=key)] == [comparable(r) for r in sorted(full, key=key)]
    on_disk = read_rows(path)
    assert all(r["plan_s"] == 123.0 for r in on_disk)  # filled in from the episodes, not recomputed
    assert [r["motion"] for r in sorted(on_disk, key=key)] == [r["motion"] for r in sorted(full, key=key)]


def _fixed_rows():
    rows = []
    for i in range(10):
        rows.append({"key": f"cosmoh2g|x|mini|test|e{i}|0", "method": "cosmoh2g", "suite": "mini", "split": "test",
                     "episode_id": f"e{i}", "seed": 0, "status": "ok" if i < 9 else "method_error",
                     "success": i < 8, "goa_deg": float(i) if i < 9 else None, "ts": 0.9 if i < 9 else 0.0,
                     "topa_deg": 10.0 + i, "demonstrator": "adult_male", "viewpoint": "exo_topdown",
                     "motion": "flip" if i < 3 else "in_plane", "plan_s": 0.1, "total_s": 1.0,
                     "privileged": False})
    return rows


def test_table_rendering_from_fixed_rows_matches_expected_text(tmp_path):
    agg = aggregate(pd.DataFrame(_fixed_rows()))
    row = agg[(agg["method"] == "cosmoh2g") & (agg["group"] == "all")].iloc[0]
    assert row["n"] == 10 and row["SR_pct"] == 80.0 and row["GOA_n"] == 9 and row["GOA_deg"] == 4.0
    assert row["TOPA_deg"] == 14.5 and row["n_error"] == 1
    md, tex = render_tables(agg, "mini")
    line = next(ln for ln in md.splitlines() if ln.startswith("| CosmoH2G | 10 |"))
    assert line.startswith(f"| CosmoH2G | 10 | 4.00 [{row['GOA_low']:.2f}, {row['GOA_high']:.2f}] | "
                           f"80.00 [{row['SR_low']:.2f}, {row['SR_high']:.2f}] |")
    assert "| 7.53 | 83.87 | 0.9672 | 10.27 |" in line  # the paper's numbers beside ours
    assert "| MimicFunc | 0 | not run |" in md
    assert "\\toprule" in tex and "CosmoH2G & 10 & 4.00" in tex


def test_test_split_is_broken_down_by_demonstrated_motion():
    agg = aggregate(pd.DataFrame(_fixed_rows()))
    flip = agg[(agg["method"] == "cosmoh2g") & (agg["group"] == "motion=flip")].iloc[0]
    rest = agg[(agg["method"] == "cosmoh2g") & (agg["group"] == "motion=in_plane")].iloc[0]
    assert (flip["n"], flip["SR_pct"], flip["GOA_deg"]) == (3, 100.0, 1.0)  # e0–e2
    assert (rest["n"], rest["SR_pct"], rest["n_error"]) == (7, 71.43, 1)  # e3–e7 succeed, e9 failed
    md, tex = render_tables(agg, "mini")
    section = md.split("## By demonstrated motion")[1]
    head = next(ln for ln in section.splitlines() if ln.startswith("| Method"))
    assert head.index("flip n") < head.index("in_plane n")  # flips first
    line = next(ln for ln in section.splitlines() if ln.startswith("| CosmoH2G |"))
    assert line.startswith(f"| CosmoH2G | 3 | 100.00 [{flip['SR_low']:.2f}, {flip['SR_high']:.2f}] | 1.00 [")
    assert "| MimicFunc |" not in section  # methods without rows are left out of this table
    assert "By demonstrated motion" in tex
    older = pd.DataFrame([{k: v for k, v in r.items() if k != "motion"} for r in _fixed_rows()])
    assert not aggregate(older)["group"].str.startswith("motion=").any()
    assert "By demonstrated motion" not in render_tables(aggregate(older), "mini")[0]


def test_leaderboard_regenerates_byte_for_byte(tmp_path):
    runs = tmp_path / "runs" / "mini"
    runs.mkdir(parents=True)
    (runs / "cosmoh2g__test__seed0.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _fixed_rows()))
    a = write_leaderboard(tmp_path / "runs", tmp_path / "a", plots=False)
    b = write_leaderboard(tmp_path / "runs", tmp_path / "b", plots=False)
    for k in a:
        assert a[k].read_bytes() == b[k].read_bytes()


def test_ray_executor_without_ray_says_how_to_install(smoke, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed: `import ray` raises
    with pytest.raises(RuntimeError, match=r"pip install 'h2g-bench\[ray\]'"):
        run(_spec(smoke, "oracle"), episodes=smoke.episode_ids("test")[:1], out=tmp_path, executor="ray",
            progress=False)


@pytest.mark.slow  # starting a local Ray instance and its workers takes a minute on 2 cores
def test_ray_executor_gives_the_rows_of_the_local_pool(smoke, tmp_path):
    ray = pytest.importorskip("ray")
    eps = smoke.episode_ids("test")
    try:
        _, a = run(_spec(smoke, "oracle"), episodes=eps, out=tmp_path / "ray", workers=2, executor="ray",
                   progress=False)
    finally:
        ray.shutdown()
    _, b = run(_spec(smoke, "oracle"), episodes=eps, out=tmp_path / "local", workers=1, progress=False)
    key = lambda r: r["episode_id"]  # noqa: E731
    assert [comparable(r) for r in sorted(a, key=key)] == [comparable(r) for r in sorted(b, key=key)]
    assert len(a) == len(eps)


def test_replays_sharing_one_env_equal_replays_on_fresh_envs(smoke):
    """Generation replays a unit's episodes on one env (one compiled scene per object): every record
    must equal a fresh env's, whatever the previous episode on that env was, including a switch of
    object (the scene recompiled) and back."""
    from h2g_bench.synth.suites import make_replay_env, oracle_replay

    by_object: dict[str, list[str]] = {}
    for e in smoke.episode_ids("test") + smoke.episode_ids("train"):
        by_object.setdefault(smoke.load(e).object_id, []).append(e)
    a, b = [ids for ids in by_object.values() if len(ids) >= 2][:2]
    order = [a[0], a[1], b[0], a[0]]
    env = make_replay_env()
    try:
        for e in order:
            ep = smoke.load(e)
            mesh = smoke.mesh(ep.object_id)
            assert oracle_replay(ep, mesh, env=env) == oracle_replay(ep, mesh), e
    finally:
        env.close()


def test_default_physical_validation_replays_what_a_default_oracle_run_does(smoke, tmp_path):
    """oracle_replay's default (as_run) replays as the runner executes, so the validation of
    validation_replay="as_run" checks exactly what `h2g-bench run --method oracle` will execute, to the bit."""
    from h2g_bench.synth.suites import oracle_replay

    eps = smoke.episode_ids("test")[:3]
    _, rows = run(_spec(smoke, "oracle"), episodes=eps, out=tmp_path, workers=1, progress=False)
    for r in rows:
        rec = oracle_replay(smoke.load(r["episode_id"]), smoke.mesh(r["object_id"]))
        assert (rec["status"], rec["success"], rec["arm"]) == (r["status"], r["success"], r["arm"])
        assert rec["topa_deg"] == r["topa_deg"]
