"""Rebuild every committed result on one generator revision: the `mini` dataset → the shipped CPU
checkpoints → every leaderboard row → the tables.

Run from the repository root. Each step skips what is already current, so the rebuild can be
interrupted and resumed, or spread over several sittings. On 2 cores it took about 4.5 hours on revision
3 (generation ~25 min; training 140 min, the sum of the checkpoints' own ``seconds``; evaluation 89 min
of episode time over 2 workers, from the committed rows). Revision 5's, on a quiet machine with its
evaluation data committed, is predicted at about 3 h: training 2 h 17 min with ``--train-jobs 2``, the
29 runs about 50 min on 2 workers (``benchmarks/training_throughput.py`` and ``benchmarks/run_cost.py``
re-time every job alone, 2026-12-21); the 4 seed-spread runs added since (``EXTRA_SEEDS``) took 6.5 min.
Measured whole on 2026-12-24 into an empty ``--stage`` (data cached, nothing else running): training 78.3 min
with ``--train-jobs 2``, the 33 runs 43.4 min, 2 h 2 min in all, on a day this machine ran the trainings
1.3–1.8× faster than on 2026-12-21. Every checkpoint hash and every row came out identical to the shipped ones
(docs/results.md). Since then a rebuild also retrains five methods with seed 1 (``TRAINING_SEEDS``) and runs
them: on 2026-12-24, a slower sitting, those five trainings took 11.5–19.0 min each two at a time (66 min of
one-core training, 37 min wall as two chains) and their 5 runs 12.3 min (CosmoH2G's and Direct's on one worker
beside a training), so a whole rebuild is now about 2 h 45 min on a fast day; issue 21's ≤ 2 h is for the
original 11 checkpoints and 22 runs. The CosmoH2G twin also runs on hand-scale and viewpoint (``own_splits``:
Tables 7 and 8 at seed 1), 1.8 min on 2 workers.
Running the runs beside two trainings (``--only runs`` in another shell, as the revision-5 rebuild did)
oversubscribes the 2 cores: that rebuild's trainings ran 1.7–3.9× slower than alone and its episodes up
to 2.9×, for no gain in total.

How each step decides what is current:

- a checkpoint is current when its ``provenance.json`` names the dataset's training split
  (``split_hash``); an interrupted training resumes from its ``train_state``;
- every run is continued with ``--resume``, which recomputes only the rows that are missing or whose
  episode file or checkpoint changed; the rows it sets aside (``*.jsonl.stale``) are removed after,
  since git keeps the old rows.

Usage: python tools/rebuild_results.py [--revision N] [--only data|train|runs|leaderboard] [--train-jobs 2]
       [--stage DIR] [--install DIR] [--dry-run]

A rebuild that spans several sittings trains and runs into a staging folder outside the repository
(``--stage ~/.cache/h2g-bench/rebuild-g5``: the same relative checkpoint paths, so each provenance reads
as an in-place build's; the rows go to ``DIR/leaderboard/runs``, each learned run on its staged checkpoint)
and then moves the whole set in with one commit (``--install DIR``: checkpoints and rows, then the runs,
which find every staged row current, and the leaderboard). The runs of the methods that train nothing
(oracle, noop, retarget, computed, MimicFunc, 3DFlowAction) need no checkpoint, so
``--stage DIR --only runs`` can do them in a sitting of their own (beside the training they only slow it,
above); the learned ones are skipped until their staged checkpoint is trained, and done by the next
``--only runs``.

Why stage: git keeps every committed version of a checkpoint, and a submission's diffs are capped (256
MiB): committing the eleven checkpoints (~70 MB) staged in the repository and then moving them counted
them four times (staged, moved, and the old set removed) and the whole submission of sessions 18–19 was
refused for its size. Commit checkpoints once, in place.

``--train-jobs 2`` trains two checkpoints at once, each on one thread, the longest first by what the
committed checkpoints took (an ablation that reuses CosmoH2G's Stage I waits for it): on 2 cores one
training step takes 0.65 s on one thread against 0.42 s on two, so two one-thread trainings finish 1.2×
sooner than the same two one after the other (measured on the Stage II network of the `cpu` preset).
The weights differ from a two-thread training (a reduction split over other threads rounds otherwise);
each checkpoint's provenance records its ``torch_threads``. The tool prints what each step took at the end.

The commands are those of ``leaderboard/README.md``; keep the two lists equal.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

CK = "methods/cosmoh2g/checkpoints"
# (method, checkpoint folder, extra arguments) in dependency order: Stage-II-only ablations reuse
# cosmoh2g's Stage I
TRAIN = [
    ("cosmoh2g", f"{CK}/cosmoh2g-cpu-mini", []),
    ("cosmoh2g-no-end-action", f"{CK}/cosmoh2g-no-end-action-cpu-mini", ["--stage1-from", f"{CK}/cosmoh2g-cpu-mini"]),
    ("direct", f"{CK}/direct-cpu-mini", ["--stage1-from", f"{CK}/cosmoh2g-cpu-mini"]),
    ("cosmoh2g-no-contact-map", f"{CK}/cosmoh2g-no-contact-map-cpu-mini", []),
    ("cosmoh2g-matrix", f"{CK}/cosmoh2g-matrix-cpu-mini", []),
    ("cosmoh2g-quat", f"{CK}/cosmoh2g-quat-cpu-mini", []),
    ("dit", "methods/dit/checkpoints/dit-cpu-mini", []),
    ("diffusion-policy", "methods/diffusion_policy/checkpoints/diffusion-policy-cpu-mini", []),
    ("act", "methods/act/checkpoints/act-cpu-mini", []),
    ("track2act", "methods/track2act/checkpoints/track2act-cpu-mini", []),
    ("im2flow2act", "methods/im2flow2act/checkpoints/im2flow2act-cpu-mini", []),
]
# what a training changes from generator revision 4 on, whose captures are RGB-D: Im2Flow2Act takes the
# 3-D object flow its own pipeline derives from depth (issue 19 item 4); revisions ≤ 3 have 2-D tracks only
RGBD_TRAIN_SETS = {"methods/im2flow2act/checkpoints/im2flow2act-cpu-mini": ["--set", "flow=3d"]}
# and, to report what the 3-D flow gave it, the same method on the 2-D flow (the only flow before revision 4)
RGBD_TRAIN = [("im2flow2act", "methods/im2flow2act/checkpoints/im2flow2act-2d-cpu-mini", [])]
# the learned methods also trained with another seed, each into ``<name>-train-seed<N>-cpu-mini`` beside the
# shipped folder and run as ``<method>-train-seed<N>`` (h2g_bench.training_seeds: the claims re-tested with
# them). Why these five: CosmoH2G is arm A of every claim, Direct the arm whose seed-0 win it is, and ACT,
# Track2Act and DiT are the learned baselines the claims table compares it with on SR within a few points;
# the other learned arms (Diffusion Policy, Im2Flow2Act, the four ablations) would add about 2 h of one-core
# training per rebuild. Their cost: about 60 min of one-core training (30 min of a rebuild at two jobs),
# 7 runs (CosmoH2G's on its three splits), 22 MB of weights.
TRAINING_SEEDS: dict[int, tuple[str, ...]] = {1: ("cosmoh2g", "direct", "act", "track2act", "dit")}


def twin_folder(out: str, seed: int) -> str:
    """``methods/x/checkpoints/x-cpu-mini`` → ``methods/x/checkpoints/x-train-seed<seed>-cpu-mini``."""
    folder = Path(out)
    if not folder.name.endswith("-cpu-mini"):
        raise ValueError(f"{out}: a shipped folder is named <name>-cpu-mini")
    return str(folder.with_name(f"{folder.name.removesuffix('-cpu-mini')}-train-seed{seed}-cpu-mini"))


def seed_twins(train: list[tuple[str, str, list[str]]]) -> list[tuple[int, str, str, list[str]]]:
    """The :data:`TRAINING_SEEDS` trainings as (seed, method, folder, extra arguments): each one's shipped entry
    of ``train`` with ``--seed N``, into its twin folder, a reused Stage I taken from the twin of the same seed."""
    return [(seed, method, twin_folder(folder, seed),
             [*(twin_folder(x, seed) if prev == "--stage1-from" else x for prev, x in zip(["", *extra], extra)),
              "--seed", str(seed)])
            for seed, methods in TRAINING_SEEDS.items() for method, folder, extra in train if method in methods]


# (method, split, label, --set overrides)
RUNS = [
    *[(m, s, "", []) for s in ("test", "hand-scale", "viewpoint") for m in ("oracle", "noop", "cosmoh2g")],
    ("retarget", "test", "", []),
    ("computed", "test", "", []),
    ("cosmoh2g", "test", "cosmoh2g-ddim50", ["sampler=ddim", "sample_steps=50"]),
    ("cosmoh2g", "test", "cosmoh2g-ddim10", ["sampler=ddim", "sample_steps=10"]),
    *[(m, "test", "", []) for m in ("cosmoh2g-no-end-action", "direct", "cosmoh2g-no-contact-map", "cosmoh2g-matrix",
                                    "cosmoh2g-quat", "dit", "diffusion-policy", "act", "track2act", "im2flow2act",
                                    "mimicfunc", "3dflowaction")],
    ("im2flow2act", "test", "im2flow2act-ddpm50", ["sampler=ddpm", "sample_steps=50"]),
]
# from revision 4 on (RGB-D captures): the track-based baselines once more without the depth readings,
# on the same tracks, and Im2Flow2Act on 2-D flow, to report what depth gave each (issue 19 item 4);
# a fifth element is the checkpoint the run uses
RGBD_RUNS = [*[(m, "test", f"{m}-mono", ["use_depth=false"]) for m in ("mimicfunc", "3dflowaction")],
             ("im2flow2act", "test", "im2flow2act-2d", [], RGBD_TRAIN[0][1])]
# evaluation seeds beyond 0 (the tables' seed) of a run, by (label, split): CosmoH2G under its two samplers
# re-run with other seeds on the same cases, so that every method or sampler difference can be read against
# what re-seeding one method does (h2g_bench.seed_spread; issue 21 item 4's sampler comparison rests on it)
EXTRA_SEEDS: dict[tuple[str, str], tuple[int, ...]] = {("cosmoh2g", "test"): (1, 2),
                                                       ("cosmoh2g-ddim10", "test"): (1, 2)}
RUNS_DIR = Path("leaderboard/runs")


TIMES: list[tuple[str, float]] = []  # (step, wall seconds), printed at the end


def sh(cmd: list[str], dry: bool, label: str = "", cwd: Path | None = None) -> None:
    print("+", " ".join(cmd), flush=True)
    if not dry:
        t = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=cwd)
        TIMES.append((label or " ".join(cmd[1:4]), time.perf_counter() - t))


def trained(rev: int) -> list[tuple[str, str, list[str]]]:
    """The checkpoints a rebuild on revision ``rev`` trains, in dependency order."""
    return TRAIN + (RGBD_TRAIN if rev >= 4 else []) + [twin[1:] for twin in seed_twins(TRAIN)]


def own_splits(method: str) -> list[str]:
    """The splits ``method`` runs on under its own name (:data:`RUNS`): a training-seed twin runs on the same
    ones, so that every claim its seed-0 rows are in (CosmoH2G's Tables 7 and 8 too) is re-tested with it."""
    return [split for m, split, label, _sets in RUNS if m == method and not label]


def runs(rev: int) -> list[tuple]:
    """The runs a rebuild on revision ``rev`` executes (the depth comparison needs RGB-D captures)."""
    twins = [(m, split, f"{m}-train-seed{seed}", [], out) for seed, m, out, _x in seed_twins(TRAIN)
             for split in own_splits(m)]
    return RUNS + (RGBD_RUNS if rev >= 4 else []) + twins


def run_seeds(run: tuple) -> tuple[int, ...]:
    """The evaluation seeds a run is executed with: 0, and its :data:`EXTRA_SEEDS`."""
    method, split, label = run[:3]
    return (0, *EXTRA_SEEDS.get((label or method, split), ()))


def run_files(rev: int) -> list[str]:
    """The row files (``<label>__<split>__seed<N>``, without ``.jsonl``) a rebuild on revision ``rev`` writes."""
    return [f"{run[2] or run[0]}__{run[1]}__seed{seed}" for run in runs(rev) for seed in run_seeds(run)]


def install(stage: Path, entries: list[tuple[str, str, list[str]]], dry: bool) -> None:
    """Copy every staged checkpoint folder (``entries`` under ``stage``) over the repository's, then the
    staged rows (``--stage`` runs) over the committed ones of the same run."""
    for method, out, _ in entries:
        src = stage / out
        if not (src / "provenance.json").exists():
            raise SystemExit(f"{src}: no staged checkpoint of {method}; train it first (--stage {stage})")
    for _, out, _ in entries:
        print(f"+ install {stage / out} -> {out}", flush=True)
        if not dry:
            shutil.rmtree(out, ignore_errors=True)
            shutil.copytree(stage / out, out, ignore=shutil.ignore_patterns("train_state*"))
    staged_rows = stage / RUNS_DIR / "mini"
    for f in sorted(staged_rows.glob("*.jsonl")) if staged_rows.is_dir() else []:
        print(f"+ install {f} -> {RUNS_DIR / 'mini' / f.name}", flush=True)
        if not dry:
            (RUNS_DIR / "mini").mkdir(parents=True, exist_ok=True)
            shutil.copyfile(f, RUNS_DIR / "mini" / f.name)


def suite_args(rev: int) -> list[str]:
    """The suite every step of a rebuild on revision ``rev`` works on."""
    return ["--suite", "mini", "--data-revision", str(rev)]


def run_commands(rev: int, cli: list[str], workers: int,
                 stage: Path | None) -> list[tuple[str, list[str], Path | None]]:
    """(label, command, checkpoint folder or None) of every run of a rebuild on revision ``rev``.

    With a ``stage`` the rows go to ``stage/leaderboard/runs`` and a learned method runs its staged
    checkpoint: the rows are keyed by the weights' hash, not their path, so they stay current once
    ``--install`` has copied both in. Without one a learned run takes the checkpoint its method ships
    (or the run's own, a fifth element)."""
    out_dir = RUNS_DIR if stage is None else stage / RUNS_DIR
    trained_at = {}
    for method, out, _ in trained(rev):
        trained_at.setdefault(method, out)
    cmds = []
    for run in runs(rev):
        method, split, label, sets, *checkpoint = run
        cmd = [*cli, "run", "--method", method, *suite_args(rev), "--split", split,
               "--workers", str(workers), "--out", str(out_dir), "--resume", "--quiet"]
        ck = checkpoint[0] if checkpoint else (trained_at.get(method) if stage is not None else None)
        ck_path = None if ck is None else (stage or Path()) / ck
        if ck_path is not None:
            cmd += ["--checkpoint", str(ck_path)]
        for s in sets:
            cmd += ["--set", s]
        if label:
            cmd += ["--label", label]
        for seed in run_seeds(run):
            name = f"run {label or method} {split}" + (f" seed {seed}" if seed else "")
            cmds.append((name, cmd + (["--seed", str(seed)] if seed else []), ck_path))
    return cmds


def expected_seconds(out: str, method: str) -> float:
    """How long training ``out`` took last time (its committed checkpoint's stages, a reused Stage I not
    counted); for a checkpoint never trained, what ``method``'s shipped one took; else 0. Only an
    ordering key: the next training may be on other data."""
    def took(folder: str) -> float:
        prov = Path(folder) / "provenance.json"
        if not prov.exists():
            return 0.0
        stages = json.loads(prov.read_text()).get("train", {}).get("stages", {})
        return float(sum(st.get("seconds", 0.0) for st in stages.values() if "from" not in st))

    return took(out) or max((took(o) for m, o, _ in TRAIN if m == method), default=0.0)


def train_all(jobs: list[tuple[str, list[str], str | None]], n_parallel: int, dry: bool,
              cwd: Path | None = None, expected: dict[str, float] | None = None) -> None:
    """Run training commands ``(label, cmd, depends_on_label)``, ``n_parallel`` at a time, each with
    ``cores // n_parallel`` threads; a job starts once the job it depends on has finished, the longest
    of those ready first (``expected`` seconds per label), so that a short job fills the end, not a long one."""
    if n_parallel <= 1:
        for label, cmd, _ in jobs:
            sh(cmd, dry, f"train {label}", cwd)
        return
    jobs = sorted(jobs, key=lambda j: -(expected or {}).get(j[0], 0.0))  # stable: ties keep their order
    threads = str(max(1, (os.cpu_count() or 2) // n_parallel))
    env = {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
    waiting, running = list(jobs), {}
    done = {d for _, _, d in jobs} - {label for label, _, _ in jobs}  # dependencies already current
    while waiting or running:
        for job in list(waiting):
            label, cmd, dep = job
            if len(running) < n_parallel and (dep is None or dep in done):
                print(f"+ [{threads} thread(s)]", " ".join(cmd), flush=True)
                waiting.remove(job)
                running[label] = (None if dry else subprocess.Popen(cmd, env=env, cwd=cwd), time.perf_counter())
        if not running:  # only jobs whose dependency failed are left
            raise SystemExit(f"cannot start {[j[0] for j in waiting]}: what they depend on did not finish")
        time.sleep(0 if dry else 5)
        for label, (proc, t0) in list(running.items()):
            code = 0 if proc is None else proc.poll()
            if code is None:
                continue
            del running[label]
            if code:
                for other, _ in running.values():
                    if other is not None:
                        other.wait()
                raise SystemExit(f"training {label} failed (exit {code}); rerun to resume")
            done.add(label)
            if proc is not None:
                TIMES.append((f"train {label}", time.perf_counter() - t0))


def print_times(started: float) -> None:
    if not TIMES:
        return
    print(f"\n{'step':60s} {'wall':>9s}")
    for label, sec in TIMES:
        print(f"{label:60s} {sec / 60:8.1f}m")
    print(f"{'all (wall, from the start)':60s} {(time.perf_counter() - started) / 60:8.1f}m")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--revision", type=int, default=None, help="generator revision (default: the current one)")
    ap.add_argument("--only", choices=("data", "train", "runs", "leaderboard"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--train-jobs", type=int, default=1, help="checkpoints trained at once (threads split between them)")
    ap.add_argument("--stage", type=Path, help="train and run into this folder instead of the repository "
                                               "(data, train and runs; the leaderboard after --install)")
    ap.add_argument("--install", type=Path, help="copy a staged set of checkpoints (and rows) into the repository, "
                                                 "then go on")
    ap.add_argument("--dry-run", action="store_true")
    a = ap.parse_args()
    if a.stage and a.only == "leaderboard":
        raise SystemExit("--stage writes nothing in the repository: install the staged set (--install DIR), "
                         "then build the leaderboard")
    if a.stage and a.install:
        raise SystemExit("--stage and --install: stage first, then install (the install goes on in the repository)")

    from h2g_bench.data.io import Dataset
    from h2g_bench.synth.suites import GENERATOR_REVISION, ensure_suite, suite_root

    started = time.perf_counter()
    rev = GENERATOR_REVISION if a.revision is None else a.revision
    if a.install:
        install(a.install.expanduser(), trained(rev), a.dry_run)
    cli = [str(Path(sys.executable).with_name("h2g-bench"))]
    suite = suite_args(rev)
    steps = [a.only] if a.only else ["data", "train", "runs"] if a.stage else ["data", "train", "runs", "leaderboard"]
    stage = a.stage.expanduser().resolve() if a.stage else None
    if "data" in steps:
        sh([*cli, "data", "generate", *suite, "--workers", str(a.workers)], a.dry_run, "data generate")
    root = suite_root("mini", revision=rev)
    if a.dry_run and not (root / "dataset.json").exists():
        train_hash = None  # a dry run generates nothing: every checkpoint counts as stale
    else:
        train_hash = Dataset(ensure_suite("mini", revision=rev, workers=a.workers)).split_hash("train")
    if "train" in steps:
        jobs = []
        for method, out, extra in trained(rev):
            prov = (stage or Path()) / out / "provenance.json"
            if prov.exists() and json.loads(prov.read_text()).get("split_hash") == train_hash:
                print(f"= {method}: checkpoint current ({out})")
                continue
            # jobs are named by their folder (two may train one method); one waits for the checkpoint
            # its --stage1-from names
            dep = next((Path(o).name for _m, o, _ in trained(rev) if o in extra), None)
            sets = RGBD_TRAIN_SETS.get(out, []) if rev >= 4 else []
            jobs.append((Path(out).name, [*cli, "train", "--method", method, "--config", "cpu", *suite, "--out", out,
                                          "--quiet", *extra, *sets], dep))
        if stage is not None:
            stage.mkdir(parents=True, exist_ok=True)
        expected = {Path(out).name: expected_seconds(out, m) for m, out, _x in trained(rev)}
        train_all(jobs, a.train_jobs, a.dry_run, stage, expected)
    if "runs" in steps:
        for label, cmd, ck in run_commands(rev, cli, a.workers, stage):
            if stage is not None and ck is not None and not (ck / "provenance.json").exists() and not a.dry_run:
                print(f"= {label}: its staged checkpoint is not trained yet ({ck}); a later --only runs does it")
                continue
            sh(cmd, a.dry_run, label)
        from h2g_bench.run_files import STALE_SUFFIXES

        rows_dir = (RUNS_DIR if stage is None else stage / RUNS_DIR) / "mini"
        stale = sorted(f for f in rows_dir.iterdir() if f.name.endswith(STALE_SUFFIXES)) if rows_dir.is_dir() else []
        for f in stale:  # set aside by --resume; git keeps them
            print(f"- {f}: rows of other episodes or weights, removed")
            if not a.dry_run:
                f.unlink()
    if "leaderboard" in steps:
        sh([*cli, "leaderboard", "--runs", str(RUNS_DIR), "--out", "leaderboard"], a.dry_run)
        sh([*cli, "data", "stats", *suite, "--png", "leaderboard/dataset_mini.png"], a.dry_run)
    print_times(started)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
