"""The ``h2g-bench`` command line.

Exit codes: 0 success, 1 a run finished but something failed to be written, 2 bad input or a
command that is not available yet (it says so; it never pretends).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from h2g_bench import __version__


class CLIError(Exception):
    """A user-facing error: printed without a traceback, exit status 2."""


def _default_workers() -> int:
    import os

    return max(1, min(2, os.cpu_count() or 1))


def _revision(a: argparse.Namespace) -> int:
    from h2g_bench.synth.suites import DRAFT_REVISIONS, GENERATOR_REVISION, REVISIONS

    rev = GENERATOR_REVISION if a.data_revision is None else a.data_revision
    if rev not in REVISIONS and rev not in DRAFT_REVISIONS:
        raise CLIError(f"unknown --data-revision {rev}; known: {', '.join(map(str, REVISIONS))}, "
                       f"drafts: {', '.join(map(str, DRAFT_REVISIONS)) or 'none'}")
    if rev in DRAFT_REVISIONS:
        print(f"[h2g-bench] generator revision {rev} is a draft: its preset may change before it "
              "becomes the default; results on it are not comparable across commits", file=sys.stderr)
    return rev


# ----------------------------------------------------------------------------- data
def cmd_data_generate(a: argparse.Namespace) -> int:
    from h2g_bench.synth.suites import SUITES, build_dataset, suite_root

    if a.objects:
        return _generate_user_suite(a)
    if a.suite not in SUITES:
        raise CLIError(f"unknown suite '{a.suite}'; known: {', '.join(SUITES)}")
    rev = _revision(a)
    root = Path(a.out) if a.out else suite_root(a.suite, a.data_seed, rev)
    build_dataset(root, a.suite, a.data_seed, workers=a.workers or _default_workers(), progress=not a.quiet,
                  revision=rev, eval_from_pack=not a.regenerate_eval)
    meta = json.loads((root / "dataset.json").read_text())
    print(f"dataset: {root}\ncounts: {json.dumps(meta['counts'])}\nhash: {meta['content_hash']}")
    if "eval_from_pack" in meta:
        print(f"evaluation splits: copied from the committed pack {meta['eval_from_pack']['pack']} "
              "(--regenerate-eval generates them here)")
    return 0


def _generate_user_suite(a: argparse.Namespace) -> int:
    """`data generate --objects DIR`: a suite from the user's meshes (h2g_bench.synth.user_objects)."""
    from h2g_bench.cache import cache_dir
    from h2g_bench.data.meshes import MeshError
    from h2g_bench.data.schema import FORMAT_VERSION
    from h2g_bench.synth.suites import build_user_dataset
    from h2g_bench.synth.user_objects import ObjectLibraryError, read_library

    rev = _revision(a)
    name = a.name or Path(a.objects).resolve().name
    try:
        objects = read_library(a.objects, a.manifest, units=a.units, scale_to=a.scale_to)  # all checked first
    except (ObjectLibraryError, MeshError) as e:
        raise CLIError(str(e)) from e
    root = Path(a.out) if a.out else cache_dir() / "datasets" / f"h2g-user-{name}-v{FORMAT_VERSION}-g{rev}-seed{a.data_seed}"
    build_user_dataset(root, objects, name, a.data_seed, workers=a.workers or _default_workers(),
                       test_cases=a.test_cases, train_episodes=a.train_episodes, progress=not a.quiet, revision=rev)
    meta = json.loads((root / "dataset.json").read_text())
    print(f"dataset: {root}\ncounts: {json.dumps(meta['counts'])}\nhash: {meta['content_hash']}")
    for short in meta["objects_short_of_cases"]:
        reasons = ", ".join(f"{k} ×{v}" for k, v in sorted(short["rejected"].items(), key=lambda kv: -kv[1])[:3])
        print(f"  {short['object_id']}: {short['kept']} of {short['planned']} cases ({reasons or 'no reason recorded'})")
    return 0


def _open_dataset(a: argparse.Namespace):
    from h2g_bench.data.io import Dataset
    from h2g_bench.synth.suites import ensure_suite

    root = Path(a.dataset) if getattr(a, "dataset", None) else ensure_suite(a.suite, a.data_seed,
                                                                             workers=_default_workers(),
                                                                             revision=_revision(a))
    return Dataset(root)


def _dataset_with(a: argparse.Namespace, episode_id: str):
    ds = _open_dataset(a)
    if episode_id not in ds.rows:
        raise CLIError(f"episode '{episode_id}' is not in {ds.root}")
    return ds


def cmd_data_stats(a: argparse.Namespace) -> int:
    from h2g_bench.synth.stats import dataset_stats, write_stats_png

    ds = _open_dataset(a)
    text, stats = dataset_stats(ds)
    print(text)
    if a.png:
        write_stats_png(ds, Path(a.png))
        print(f"wrote {a.png}")
    if a.json:
        Path(a.json).write_text(json.dumps(stats, indent=2, sort_keys=True))
    return 0


def cmd_data_validate(a: argparse.Namespace) -> int:
    from h2g_bench.data.schema import DatasetError

    ds = _open_dataset(a)
    ds.verify()
    n = 0
    for eid in ds.episode_ids():
        try:
            ds.load(eid)
        except DatasetError as e:
            raise CLIError(str(e)) from e
        n += 1
    print(f"{ds.root}: {n} episodes valid; hashes match")
    return 0


def cmd_data_show(a: argparse.Namespace) -> int:
    ds = _dataset_with(a, a.episode)
    ep = ds.load(a.episode)
    if a.viewer:
        return _show_viewer(ep, Path(a.out or f"{a.episode}.html"))
    print(json.dumps({"manifest": ds.rows[a.episode], "attrs": ep.attrs, "extra": ep.extra,
                      "shapes": {k: list(v.shape) for k, v in ep.arrays.items()}}, indent=2, sort_keys=True,
                     default=str))
    return 0


def _show_viewer(ep, out: Path) -> int:
    """Write the 3-D viewer; open it where there is a display to open it on."""
    import os
    import webbrowser

    from h2g_bench.episode_viewer import ViewerError, write_viewer

    try:
        write_viewer(ep, out)
    except ViewerError as e:
        raise CLIError(str(e)) from e
    display = sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if display and webbrowser.open(out.resolve().as_uri()):
        print(f"wrote {out} and opened it in a browser")
    else:
        print(f"wrote {out} (no display here: open it in a browser anywhere; it is self-contained)")
    return 0


def cmd_data_import(a: argparse.Namespace) -> int:
    from h2g_bench.data.schema import DatasetError
    from h2g_bench.synth.importer import import_recordings

    try:
        out = import_recordings(a.source, a.out, name=a.name, validate_physics=not a.no_physics, progress=not a.quiet,
                                overwrite=a.overwrite)
    except DatasetError as e:
        raise CLIError(str(e)) from e
    from h2g_bench.data.io import Dataset

    ds = Dataset(out)
    print(f"imported {len(ds.rows)} episodes → {out} (hash {ds.hash[:16]}; flagged by the oracle replay: "
          f"{ds.meta['counts']['flagged']}); evaluate with `h2g-bench run --dataset {out} --split test ...`")
    return 0


# ----------------------------------------------------------------------------- methods / train
def cmd_methods(a: argparse.Namespace) -> int:
    from h2g_bench.registry import discover

    for name, cls in sorted(discover().items()):
        doc = (cls.__doc__ or sys.modules[cls.__module__].__doc__ or "").strip().splitlines()
        print(f"{name:24s} {'learned' if getattr(cls, 'learned', False) else 'non-learned':12s} "
              f"{doc[0] if doc else ''}")
    return 0


def cmd_train(a: argparse.Namespace) -> int:
    from h2g_bench.learning.fit import fit_method, parse_overrides
    from h2g_bench.registry import get_method_class
    from h2g_bench.synth.suites import ensure_suite

    cls = get_method_class(a.method)
    if not getattr(cls, "learned", False):
        raise CLIError(f"method '{a.method}' has nothing to train (it is not a learned method)")
    overrides = parse_overrides(a.set or [])
    if a.seed is not None:
        overrides["seed"] = a.seed
    root = Path(a.dataset) if a.dataset else ensure_suite(a.suite, a.data_seed, revision=_revision(a))
    out = Path(a.out) if a.out else Path("checkpoints") / f"{a.method}-{a.config}-{a.suite}"
    extra = {"stage1_from": a.stage1_from} if a.stage1_from else {}
    report = fit_method(a.method, root, out, preset=a.config, overrides=overrides, suite=a.suite,
                        resume=not a.no_resume, progress=not a.quiet, **extra)
    print(json.dumps(report, indent=2))
    return 0


# ----------------------------------------------------------------------------- run / leaderboard
def cmd_run(a: argparse.Namespace) -> int:
    from h2g_bench.data.io import Dataset
    from h2g_bench.leaderboard import summary_table
    from h2g_bench.registry import get_method_class, make_method, stale_warning
    from h2g_bench.runner import RunExistsError, RunSpec, checkpoint_hash_of, run
    from h2g_bench.synth.suites import ensure_suite

    get_method_class(a.method)  # fail fast on an unknown name, before generating data
    root = Path(a.dataset) if a.dataset else ensure_suite(a.suite, a.data_seed, workers=a.workers,
                                                          revision=_revision(a), split=a.split)
    ds = Dataset(root)
    if a.split not in ds.splits():
        raise CLIError(f"split '{a.split}' not in {root} (has: {', '.join(ds.splits())})")
    from h2g_bench.learning.fit import parse_overrides

    kwargs = parse_overrides(a.set or [])
    if kwargs and not a.label:
        raise CLIError("--set changes the method's results: give the run a --label (e.g. cosmoh2g-ddim50)")
    method = make_method(a.method, a.checkpoint, **kwargs)  # fail fast on a missing or mismatched checkpoint
    stale = stale_warning(method, ds)
    if stale:
        print(f"h2g-bench: warning: {stale}", file=sys.stderr)
    episodes = ds.episode_ids(a.split, include_flagged=False)
    if a.limit:
        episodes = episodes[: a.limit]
    # rows carry the name of the data they scored: a --dataset folder's own suite name, never the
    # default suite's (whose folder under runs/ holds that suite's results)
    suite = str(ds.meta.get("suite") or ds.name) if a.dataset else a.suite
    spec = RunSpec(method=a.method, suite=suite, split=a.split, seed=a.seed, checkpoint=a.checkpoint,
                   dataset_root=str(root), timeout_s=a.timeout, method_kwargs=kwargs, label=a.label or "")
    common = dict(episodes=episodes, out=Path(a.out), resume=a.resume, overwrite=a.overwrite, progress=not a.quiet,
                  checkpoint_hash=checkpoint_hash_of(method))
    try:
        if a.num_envs > 1:
            from h2g_bench.vector_runner import run_vector

            path, rows = run_vector(spec, num_envs=a.num_envs, **common)
        else:
            path, rows = run(spec, workers=a.workers, executor=a.executor, **common)
    except RunExistsError as e:
        raise CLIError(str(e)) from e
    except ValueError as e:
        if a.num_envs > 1 and "--num-envs" in str(e):
            raise CLIError(str(e)) from e
        raise
    print(f"\n{spec.name} on {suite}/{a.split} (seed {a.seed}) → {path}")
    print(summary_table(rows))
    return 0


def cmd_leaderboard(a: argparse.Namespace) -> int:
    from h2g_bench.leaderboard import write_leaderboard

    try:
        written = write_leaderboard(a.runs, a.out, suite=a.suite, plots=not a.no_plots)
    except FileNotFoundError as e:
        raise CLIError(str(e)) from e
    for p in written.values():
        print(f"wrote {p}")
    from h2g_bench.leaderboard import stale_counts

    n_stale, n_files = stale_counts(a.runs)
    if n_stale:
        print(f"not counted: {n_stale} rows that --resume set aside (other episode contents, weights or settings) "
              f"in {n_files} stale file(s) under {a.runs}")
    return 0


def cmd_report(a: argparse.Namespace) -> int:
    from h2g_bench.data.io import Dataset
    from h2g_bench.results_site import SiteError, write_site

    ds = None
    if a.gallery > 0:
        if a.dataset:
            ds = Dataset(a.dataset)
        else:  # the cached suite, never a generation started by a report
            from h2g_bench.make_env import cached_suite

            try:
                ds = Dataset(cached_suite(a.suite, a.data_seed, _revision(a)))
            except FileNotFoundError as e:
                print(f"no gallery: {e}")
    try:
        index = write_site(a.runs, a.out, suite=a.suite, dataset=ds, gallery_per_method=a.gallery, camera=a.camera,
                           progress=not a.quiet)
    except SiteError as e:
        raise CLIError(str(e)) from e
    print(f"wrote {index} (open it in a browser; no server needed)")
    return 0


def cmd_render(a: argparse.Namespace) -> int:
    from h2g_bench.render import VideoFormatError, check_video_format, render_episode

    try:
        check_video_format(Path(a.output))  # before loading anything
    except VideoFormatError as e:
        raise CLIError(str(e)) from e
    ds = _dataset_with(a, a.episode)
    out = render_episode(ds, a.episode, a.method, Path(a.output), camera=a.camera, checkpoint=a.checkpoint,
                         plan_file=a.plan)
    print(f"wrote {out}")
    return 0


# ----------------------------------------------------------------------------- parser
def _suite_args(q: argparse.ArgumentParser, dataset: bool = True) -> None:
    """The options every command that reads a suite shares."""
    q.add_argument("--suite", default="mini", help="mini (default), full or smoke")
    q.add_argument("--data-seed", dest="data_seed", type=int, default=0, help="generator seed of the suite")
    q.add_argument("--data-revision", dest="data_revision", type=int, default=None,
                   help="generator revision of the suite (default: the current one; see `data generate --help`)")
    if dataset:
        q.add_argument("--dataset", help="a dataset folder instead of the suite's cached one")


def _add_data_parsers(sub) -> None:
    """`h2g-bench data generate|stats|validate|show|import`."""
    d = sub.add_parser("data", help="generate, inspect and validate datasets")
    dsub = d.add_subparsers(dest="data_command", required=True)
    g = dsub.add_parser("generate", help="generate a suite's dataset (cached; resumable)",
                        description="Generate a suite's dataset into the cache (or --out); resumable. "
                        "--data-revision picks a generator revision (a preset in h2g_bench.synth.suites.REVISIONS, "
                        "each described there and in docs/data.md); the default is the revision "
                        "the shipped checkpoints and committed results were made on (GENERATOR_REVISION). "
                        "Every revision keeps its own cache folder and rebuilds byte for byte; a draft "
                        "revision (DRAFT_REVISIONS, opt-in) is still under construction and its folder names "
                        "a hash of its preset.")
    _suite_args(g, dataset=False)
    g.add_argument("--workers", type=int, default=0, help="processes (default: min(2, cores))")
    g.add_argument("--out", help="output folder (default: the cache)")
    g.add_argument("--regenerate-eval", dest="regenerate_eval", action="store_true",
                   help="generate the evaluation splits here too, instead of copying the committed eval pack's "
                        "(data/eval); the dataset's hash then shows whether this machine reproduces the pack")
    g.add_argument("--quiet", action="store_true")
    u = g.add_argument_group("your own objects (instead of --suite; see h2g_bench/synth/user_objects.py)")
    u.add_argument("--objects", help="a folder of meshes (OBJ, STL, PLY, GLB/GLTF, OFF): one object each")
    u.add_argument("--manifest", help="CSV: file[,object_id,category,family,units,scale_to,split] per object")
    u.add_argument("--units", default="m", choices=("m", "cm", "mm"), help="the meshes' units (default m)")
    u.add_argument("--scale-to", dest="scale_to", type=float, default=None,
                   help="scale every mesh so that its longest side is this many metres")
    u.add_argument("--name", help="the suite's name (default: the folder's name)")
    u.add_argument("--test-cases", dest="test_cases", type=int, default=4, help="evaluation cases per test object")
    u.add_argument("--train-episodes", dest="train_episodes", type=int, default=3,
                   help="training episodes per train / val object")
    g.set_defaults(func=cmd_data_generate)
    s = dsub.add_parser("stats", help="counts, category mix, similarity and rotation-range histograms")
    _suite_args(s)
    s.add_argument("--png", help="write the histograms (paper Fig. 2 style) to this PNG")
    s.add_argument("--json", help="write the statistics as JSON")
    s.set_defaults(func=cmd_data_stats)
    v = dsub.add_parser("validate", help="check every file against the schema and the hashes")
    _suite_args(v)
    v.set_defaults(func=cmd_data_validate)
    sh = dsub.add_parser("show", help="print one episode's metadata and array shapes")
    sh.add_argument("episode")
    sh.add_argument("--viewer", action="store_true",
                    help="write the episode in 3-D over time as a self-contained HTML file (the [viewer] extra)")
    sh.add_argument("--out", help="the viewer's file (default: EPISODE.html)")
    _suite_args(sh)
    sh.set_defaults(func=cmd_data_show)
    im = dsub.add_parser("import", help="import real paired recordings into a dataset folder",
                         description="Folder layout: see h2g_bench/synth/importer.py (objects/<id>/mesh.obj + "
                                     "object.json; episodes/<id>/meta.json, hand.npz, object.npz, umi.npz, "
                                     "camera.json[, tracks.npz]).")
    im.add_argument("source", help="the recordings folder")
    im.add_argument("--out", required=True, help="the dataset folder to create")
    im.add_argument("--name", help="dataset name (default: the source folder's name)")
    im.add_argument("--no-physics", action="store_true", help="skip the oracle replay that flags unexecutable episodes")
    im.add_argument("--overwrite", action="store_true", help="replace an existing --out folder")
    im.add_argument("--quiet", action="store_true")
    im.set_defaults(func=cmd_data_import)


def _add_methods_and_train_parsers(sub) -> None:
    """`h2g-bench methods` and `h2g-bench train`."""
    m = sub.add_parser("methods", help="list installed transfer methods (built-in and plug-ins)")
    m.set_defaults(func=cmd_methods)

    t = sub.add_parser("train", help="train a learned method")
    t.add_argument("--method", required=True)
    t.add_argument("--config", default="cpu", help="preset: cpu (default, 2-core sized), paper (GPU) or tiny")
    t.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a config field (repeatable)")
    t.add_argument("--seed", type=int, default=None, help="training seed (default: the config's, 0)")
    t.add_argument("--out", help="checkpoint folder (default: checkpoints/<method>-<config>-<suite>)")
    t.add_argument("--no-resume", action="store_true", help="start over instead of resuming from <out>/train_state")
    t.add_argument("--stage1-from", help="CosmoH2G ablations that change Stage II only: reuse this checkpoint's Stage I")
    t.add_argument("--quiet", action="store_true")
    _suite_args(t)
    t.set_defaults(func=cmd_train)


def _add_run_and_result_parsers(sub) -> None:
    """`h2g-bench run`, `leaderboard` and `render`."""
    r = sub.add_parser("run", help="evaluate a method on a suite split")
    r.add_argument("--method", required=True)
    _suite_args(r)
    r.add_argument("--split", default="test", help="test (default), hand-scale, viewpoint, val, train")
    r.add_argument("--checkpoint", help="checkpoint folder of a learned method")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a method config field at inference, e.g. sampler=ddim (needs --label)")
    r.add_argument("--label", help="name of this run's rows and file (default: the method name)")
    r.add_argument("--workers", type=int, default=_default_workers())
    r.add_argument("--executor", choices=("local", "inline", "ray"), default="local",
                   help="local: isolated worker processes (default; a crash or hang costs one row); inline: in this "
                        "process, for debugging (no isolation); ray: a Ray cluster")
    r.add_argument("--num-envs", dest="num_envs", type=int, default=1,
                   help="closed-loop policies: play on K async sub-envs of a Gymnasium vector env (same rows as "
                        "serial; the env's step limit bounds each episode, --timeout does not apply)")
    r.add_argument("--seed", type=int, default=0, help="evaluation seed (recorded in every row)")
    r.add_argument("--out", default="runs", help="folder for result rows (default: runs/)")
    r.add_argument("--resume", action="store_true", help="finish an interrupted run")
    r.add_argument("--overwrite", action="store_true", help="discard existing rows of this run")
    r.add_argument("--timeout", type=float, default=300.0, help="per-episode limit in seconds")
    r.add_argument("--limit", type=int, default=0, help="only the first N episodes (quick trials)")
    r.add_argument("--quiet", action="store_true")
    r.set_defaults(func=cmd_run)

    lb = sub.add_parser("leaderboard", help="aggregate rows into leaderboard.csv and the paper's tables")
    lb.add_argument("--runs", default="runs")
    lb.add_argument("--out", default="leaderboard")
    lb.add_argument("--suite", default=None)
    lb.add_argument("--no-plots", action="store_true")
    lb.set_defaults(func=cmd_leaderboard)

    rp = sub.add_parser("report", help="write the results as a static HTML site (leaderboard, tables, plots, gallery)")
    rp.add_argument("--runs", default="leaderboard/runs", help="folder of run files (default: the committed rows)")
    rp.add_argument("--out", default="site")
    rp.add_argument("--gallery", type=int, default=2, help="rendered test episodes per method (0: none)")
    rp.add_argument("--camera", default="third_person")
    rp.add_argument("--quiet", action="store_true")
    _suite_args(rp)
    rp.set_defaults(func=cmd_report)

    rd = sub.add_parser("render", help="render an episode executed by a method to a video")
    rd.add_argument("--episode", required=True)
    rd.add_argument("--method", default="oracle")
    rd.add_argument("--checkpoint")
    rd.add_argument("--plan", help="a plan .npz (GripperPlan.to_arrays) instead of a method")
    rd.add_argument("--camera", default="third_person")
    rd.add_argument("-o", "--output", default="episode.mp4")
    _suite_args(rd)
    rd.set_defaults(func=cmd_render)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="h2g-bench", description="Hand-to-gripper transfer benchmark (CosmoH2G) on a "
                                "simulated Galaxea R1 Lite.")
    p.add_argument("--version", action="version", version=f"h2g-bench {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (_add_data_parsers, _add_methods_and_train_parsers, _add_run_and_result_parsers):
        add(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from h2g_bench.data.meshes import MeshError
    from h2g_bench.data.schema import DatasetError
    from h2g_bench.process_pool import WorkerStartupError
    from h2g_bench.registry import UnknownMethodError
    from h2g_bench.run_files import RunLockedError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (CLIError, DatasetError, MeshError, UnknownMethodError, ValueError, RunLockedError,
            WorkerStartupError) as e:  # RunFileError and SettingsError are ValueErrors
        print(f"h2g-bench: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an unwritable --out, a full disk: say which file, keep what was written
        print(f"h2g-bench: error: {e.strerror or e} ({e.filename or 'no file named'}); rows already written "
              "are kept (rerun with --resume)", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("h2g-bench: interrupted; finished rows are kept (rerun with --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
