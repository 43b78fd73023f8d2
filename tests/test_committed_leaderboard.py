"""The committed leaderboard/ is exactly what its committed rows regenerate (issue 6)."""

from pathlib import Path

import pytest
from committed_runs import NOT_YET_REBUILT

from h2g_bench.leaderboard import write_leaderboard

ROOT = Path(__file__).resolve().parent.parent / "leaderboard"


def test_committed_tables_regenerate_byte_for_byte(tmp_path):
    rows = sorted((ROOT / "runs").rglob("*.jsonl"))
    assert rows, "leaderboard/runs/ holds the committed result rows"
    written = write_leaderboard(ROOT / "runs", tmp_path, plots=False)
    for path in written.values():
        committed = ROOT / path.name
        assert committed.exists(), f"{committed} is missing; regenerate with `h2g-bench leaderboard`"
        assert path.read_bytes() == committed.read_bytes(), f"{committed.name} differs from its rows"


def test_the_rebuild_tool_covers_every_committed_run_and_shipped_checkpoint():
    """tools/rebuild_results.py must reproduce everything committed, so a revision switch misses nothing."""
    from h2g_bench.registry import available_methods, get_method_class
    from h2g_bench.synth.suites import GENERATOR_REVISION

    tool = _rebuild_tool()
    planned = set(tool.run_files(GENERATOR_REVISION))
    committed = {f.name.removesuffix(".jsonl") for f in (ROOT / "runs" / "mini").glob("*.jsonl")}
    assert committed <= planned and {f.rsplit("__", 1)[0] for f in planned - committed} == NOT_YET_REBUILT
    assert any(not f.endswith("__seed0") for f in committed)  # the seed spread's runs are committed too
    trained = {Path(out).resolve() for _m, out, _x in tool.trained(GENERATOR_REVISION)}
    shipped = {Path(run[4]).resolve() for run in tool.runs(GENERATOR_REVISION) if len(run) > 4}  # a run's own checkpoint
    for name in available_methods():
        cls = get_method_class(name)
        if getattr(cls, "learned", False) and cls.__module__.startswith("h2g_bench.methods."):
            shipped.add(cls.shipped_checkpoint().resolve())
    assert shipped and shipped == trained


def _rebuild_tool():
    import importlib.util

    spec = importlib.util.spec_from_file_location("rebuild", ROOT.parent / "tools" / "rebuild_results.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return tool


def test_a_staged_rebuild_installs_every_checkpoint_or_none(tmp_path, monkeypatch):
    """--stage trains outside the repository; --install copies the whole set in (without resume state),
    and refuses a set with a checkpoint missing before copying anything."""
    tool = _rebuild_tool()
    monkeypatch.chdir(tmp_path)
    stage = tmp_path / "stage"
    entries = [("a", "methods/a/checkpoints/a-cpu-mini", []), ("b", "methods/b/checkpoints/b-cpu-mini", [])]
    for _, out, _ in entries[:1]:
        (stage / out / "train_state").mkdir(parents=True)
        (stage / out / "provenance.json").write_text("{}")
        (stage / out / "model.pt").write_bytes(b"new")
    old = tmp_path / entries[0][1]
    old.mkdir(parents=True)
    (old / "model.pt").write_bytes(b"old")
    with pytest.raises(SystemExit, match="b-cpu-mini"):
        tool.install(stage, entries, dry=False)
    assert (old / "model.pt").read_bytes() == b"old"  # nothing was copied
    tool.install(stage, entries[:1], dry=False)
    assert (old / "model.pt").read_bytes() == b"new" and not (old / "train_state").exists()
    # the 2-D-flow Im2Flow2Act exists only where the captures have depth (revision 4 on)
    assert tool.RGBD_TRAIN[0] not in tool.trained(3) and tool.RGBD_TRAIN[0] in tool.trained(4)


def test_staged_runs_write_outside_the_repository_on_the_staged_checkpoints_and_install_with_them(tmp_path,
                                                                                                   monkeypatch):
    """--stage runs too: rows under the stage, every learned run on its staged checkpoint (a run on the
    shipped one would score the old weights), the others on none; --install copies the rows in."""
    from h2g_bench.registry import get_method_class

    tool = _rebuild_tool()
    stage = tmp_path / "stage"
    staged = tool.run_commands(5, ["h2g-bench"], 2, stage)
    in_repo = tool.run_commands(5, ["h2g-bench"], 2, None)
    assert [c[0] for c in staged] == [c[0] for c in in_repo] and len(staged) == len(tool.run_files(5))
    for (label, cmd, ck), (_, repo_cmd, repo_ck) in zip(staged, in_repo):
        assert cmd[cmd.index("--out") + 1] == str(stage / "leaderboard" / "runs")
        assert repo_cmd[repo_cmd.index("--out") + 1] == str(Path("leaderboard/runs"))
        learned = getattr(get_method_class(cmd[cmd.index("--method") + 1]), "learned", False)
        assert (ck is not None) == learned, label
        if learned:
            assert cmd[cmd.index("--checkpoint") + 1] == str(ck) and ck.is_relative_to(stage)
            assert (stage / ck.relative_to(stage)).parent.name == "checkpoints"
        assert ("--checkpoint" in repo_cmd) == (repo_ck is not None)  # only a run's own
    # the runs with a checkpoint of their own: the 2-D-flow Im2Flow2Act and each training-seed twin, on its folder
    twins = {m: f for _seed, m, f, _x in tool.seed_twins(tool.TRAIN)}
    # (CosmoH2G's twin also on the generalisation splits, as CosmoH2G runs there: Tables 7 and 8)
    twin_runs = {f"run {m}-train-seed1 {split}": m for m in twins for split in tool.own_splits(m)}
    assert {c[0] for c in in_repo if c[2] is not None} == {"run im2flow2act-2d test", *twin_runs}
    assert {"run cosmoh2g-train-seed1 hand-scale", "run cosmoh2g-train-seed1 viewpoint"} <= set(twin_runs)
    assert "run act-train-seed1 hand-scale" not in twin_runs
    by_label_repo = {label: ck for label, _cmd, ck in in_repo}
    for label, m in twin_runs.items():
        assert by_label_repo[label] == Path(twins[m])
    # the 2-D-flow Im2Flow2Act runs its own checkpoint, the DDPM-50 variant Im2Flow2Act's
    by_label = {label: ck for label, _cmd, ck in staged}
    assert by_label["run im2flow2act-2d test"] == stage / tool.RGBD_TRAIN[0][1]
    assert by_label["run im2flow2act-ddpm50 test"] == by_label["run im2flow2act test"] != by_label["run im2flow2act-2d test"]
    assert by_label["run cosmoh2g-ddim10 test"] == stage / "methods/cosmoh2g/checkpoints/cosmoh2g-cpu-mini"
    # a run's other evaluation seeds: the same command and checkpoint, with --seed
    commands = {label: cmd for label, cmd, _ck in staged}
    for seed in (1, 2):
        assert by_label[f"run cosmoh2g-ddim10 test seed {seed}"] == by_label["run cosmoh2g-ddim10 test"]
        assert commands[f"run cosmoh2g test seed {seed}"] == [*commands["run cosmoh2g test"], "--seed", str(seed)]
    assert "--seed" not in commands["run cosmoh2g test"] and "run cosmoh2g hand-scale seed 1" not in commands

    monkeypatch.chdir(tmp_path)
    entries = [("a", "methods/a/checkpoints/a-cpu-mini", [])]
    (stage / entries[0][1]).mkdir(parents=True)
    (stage / entries[0][1] / "provenance.json").write_text("{}")
    rows = stage / "leaderboard" / "runs" / "mini"
    rows.mkdir(parents=True)
    (rows / "oracle__test__seed0.jsonl").write_text('{"new": 1}\n')
    (rows / "oracle__test__seed0.jsonl.lock").write_text("")
    (tmp_path / "leaderboard" / "runs" / "mini").mkdir(parents=True)
    (tmp_path / "leaderboard" / "runs" / "mini" / "oracle__test__seed0.jsonl").write_text('{"old": 1}\n')
    tool.install(stage, entries, dry=False)
    assert (tmp_path / "leaderboard/runs/mini/oracle__test__seed0.jsonl").read_text() == '{"new": 1}\n'
    assert not (tmp_path / "leaderboard/runs/mini/oracle__test__seed0.jsonl.lock").exists()


def test_parallel_training_starts_the_longest_ready_job_first_and_a_dependent_after_its_dependency(capsys):
    tool = _rebuild_tool()
    jobs = [("stage1", ["train", "stage1"], None), ("short", ["train", "short"], None),
            ("ablation", ["train", "ablation"], "stage1"), ("long", ["train", "long"], None)]
    tool.train_all(jobs, 2, dry=True, expected={"stage1": 900, "short": 100, "ablation": 2000, "long": 1000})
    started = [line.split()[-1] for line in capsys.readouterr().out.splitlines() if line.startswith("+ [")]
    assert started == ["long", "stage1", "ablation", "short"]


def _committed_rows(name: str) -> list[dict]:
    from h2g_bench.run_files import read_rows

    return read_rows(ROOT / "runs" / "mini" / name)


@pytest.mark.parametrize("split", ["test", "hand-scale", "viewpoint"])
def test_committed_rows_score_doing_nothing_zero_and_the_oracle_everything(split):
    """Issue 19 on the published numbers themselves: on every evaluation split of the committed rows the
    arm that holds its home pose never succeeds, and the privileged oracle (the validated trajectory) always
    does, so every SR between them measures the task."""
    noop, oracle = _committed_rows(f"noop__{split}__seed0.jsonl"), _committed_rows(f"oracle__{split}__seed0.jsonl")
    assert noop and len(noop) == len(oracle)
    assert {r["episode_id"] for r in noop} == {r["episode_id"] for r in oracle}
    assert not [r["episode_id"] for r in noop if r["success"]]
    assert [r["episode_id"] for r in oracle if not (r["status"] == "ok" and r["success"])] == []


def test_every_committed_row_scores_one_dataset():
    """Rows of two datasets (a half-finished rebuild) must never pool into one leaderboard, nor the
    evaluation seeds' rows into the seed spread: every seed's file counts (the seed-1 and seed-2 rows
    once named the committed evaluation pack, a dataset of its own hash, beside seed 0's `mini`), and
    each case was scored on one file, whichever file and seed scored it."""
    files = sorted((ROOT / "runs" / "mini").glob("*.jsonl"))
    assert any("__seed1" in f.name for f in files)
    rows = [r for f in files for r in _committed_rows(f.name)]
    hashes = {r["dataset_hash"] for r in rows}
    assert len(hashes) == 1, hashes
    episode_files: dict[str, set[str]] = {}  # episode id → the sha256 of every file that scored it
    for r in rows:
        episode_files.setdefault(r["episode_id"], set()).add(r["episode_sha256"])
    assert [e for e, h in episode_files.items() if len(h) != 1] == []


def test_training_seed_twins_are_their_shipped_methods_retrained_with_that_seed():
    """A ``<method>-train-seed<N>`` row must come from ``<method>``'s own training (same data, preset,
    overrides and command) with ``--seed N``, and the ``<method>`` rows it is compared with from seed 0:
    otherwise the training-seed section would compare two configs, not two seeds."""
    import json
    import shlex

    from h2g_bench.training_seeds import TWIN

    tool = _rebuild_tool()
    provenance = {}
    for p in (ROOT.parent / "methods").glob("*/checkpoints/*/provenance.json"):
        prov = json.loads(p.read_text())
        provenance[prov["checkpoint_hash"]] = prov
    files = [f for f in sorted((ROOT / "runs" / "mini").glob("*.jsonl")) if TWIN.match(f.name.split("__")[0])]
    assert files, "the committed rows hold training-seed twins (tools/rebuild_results.py TRAINING_SEEDS)"
    for f in files:
        label, split, seed = f.name.removesuffix(".jsonl").split("__")
        base, n = TWIN.match(label)["base"], int(TWIN.match(label)["seed"])
        twin_ck = {r["checkpoint_hash"] for r in _committed_rows(f.name)}
        base_ck = {r["checkpoint_hash"] for r in _committed_rows(f"{base}__{split}__{seed}.jsonl")}
        assert len(twin_ck) == len(base_ck) == 1 and twin_ck != base_ck, f.name
        twin, shipped = provenance[twin_ck.pop()], provenance[base_ck.pop()]
        assert (twin["seed"], shipped["seed"]) == (n, 0), f.name
        for key in ("method", "preset", "dataset_hash", "split_hash"):
            assert twin[key] == shipped[key], (f.name, key)
        assert twin["overrides"] == {**shipped["overrides"], "seed": n}, f.name  # --seed is the config's seed
        args = shlex.split(shipped["command"])
        expected = [tool.twin_folder(x, n) if prev in ("--out", "--stage1-from") else x
                    for prev, x in zip(["", *args], args)] + ["--seed", str(n)]
        assert shlex.split(twin["command"]) == expected, f.name
