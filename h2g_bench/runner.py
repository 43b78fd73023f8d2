"""``h2g-bench run``: plan, execute and score every episode of a split, resumably and in parallel.

The unit of work is one episode, keyed by (method, checkpoint hash, suite, split, episode, seed);
its seed is derived from the run seed and the episode id, so results do not depend on the worker
count or the order in which workers finish. Each finished unit appends one JSON line to the run
file (a single ``write`` of a complete line, flushed and fsynced); ``--resume`` skips keys already
present and discards a torn last line, so a killed run never loses or duplicates work.

Failures are rows too: ``method_error`` (the method raised, returned NaN or an empty plan),
``timeout`` (planning + execution over the per-episode limit), ``ik_failure`` (the arm could not
follow the plan), ``sim_error`` (the simulator failed). A failed row is scored as if the object
had not moved: SR from its start position, TOPA from its start orientation, TS = 0.
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import platform
import signal
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from h2g_bench import __version__
from h2g_bench.data.generator import derive_seed
from h2g_bench.plan import PlanError
from h2g_bench.vcs import code_commit

if TYPE_CHECKING:
    from h2g_bench.data.io import Dataset

STATUSES = ("ok", "method_error", "timeout", "ik_failure", "sim_error")
TIMING_FIELDS = ("plan_s", "reset_s", "sim_s", "score_s", "total_s", "finished_at")
# Where and when a row was computed, not what it says: a rerun on a later commit that leaves the
# numbers unchanged is the same result (``code_commit`` flags edited code for a reader, not for equality).
CIRCUMSTANCE_FIELDS = TIMING_FIELDS + ("git_commit",)


DEFAULT_RUN_SEED = 0  # the seed of `h2g-bench run` without --seed, and of RunSpec


def episode_seed(run_seed: int, episode_id: str) -> int:
    """The seed a run gives one episode: its method's ``rng`` draws from it, and (mod 2³¹) the executor.

    Derived from the episode id, not from its place in a queue, so rows do not depend on worker count
    or order; the generator's physical validation can replay with the same one (validation_replay="as_run").
    """
    return derive_seed(run_seed, episode_id)


def executor_seed(run_seed: int, episode_id: str) -> int:
    """The simulator / IK seed of an episode in a run (MuJoCo and numpy's legacy seeding take 32 bits)."""
    return episode_seed(run_seed, episode_id) % (2**31)


class EpisodeTimeout(Exception):
    pass


@dataclass(frozen=True)
class RunSpec:
    method: str
    suite: str
    split: str
    seed: int = DEFAULT_RUN_SEED
    checkpoint: str | None = None
    dataset_root: str = ""
    timeout_s: float = 300.0
    method_kwargs: dict[str, Any] = field(default_factory=dict)  # config overrides, e.g. {"sampler": "ddim"}
    label: str = ""  # the name rows and files carry (default: the method); needed when method_kwargs are set

    @property
    def name(self) -> str:
        return self.label or self.method

    def key(self, episode_id: str, checkpoint_hash: str) -> str:
        return "|".join([self.name, checkpoint_hash, self.suite, self.split, episode_id, str(self.seed)])


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    import mujoco

    return {"h2g_bench": __version__, "mujoco": mujoco.__version__, "python": platform.python_version()}


@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """SIGALRM-based limit (main thread of a process, Unix); a no-op where unavailable."""
    if seconds <= 0 or not hasattr(signal, "setitimer"):
        yield
        return
    try:
        old = signal.signal(signal.SIGALRM, _raise_timeout)
    except ValueError:  # not the main thread
        yield
        return
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _raise_timeout(signum, frame):
    raise EpisodeTimeout()


# ----------------------------------------------------------------------------- one episode
_WORKER: dict[str, Any] = {}


def _worker_state(spec: RunSpec):
    """Per-process cache: the dataset, the method instance and one env (one MuJoCo model at a time)."""
    from h2g_bench.data.io import Dataset
    from h2g_bench.envs.place import PlaceEnv
    from h2g_bench.registry import make_method

    key = (spec.method, spec.checkpoint, spec.dataset_root, json.dumps(spec.method_kwargs, sort_keys=True))
    if _WORKER.get("key") != key:
        ds = Dataset(spec.dataset_root)
        method = make_method(spec.method, spec.checkpoint, **spec.method_kwargs)
        _WORKER.update(key=key, dataset=ds, method=method, env=PlaceEnv(dataset=ds))
    return _WORKER["dataset"], _WORKER["method"], _WORKER["env"]


def checkpoint_hash_of(method: Any) -> str:
    fn = getattr(method, "checkpoint_hash", None)
    return fn() if callable(fn) else ""


TASK_FIELDS = ("motion", "rotation_deg")


def episode_task_fields(ep: Any) -> dict[str, Any]:
    """What the demonstrated task asked for, so results can be split by it (the leaderboard's motion groups).

    ``motion`` is the generator's kind (flip / in_plane / transfer; "recorded" for imported episodes)
    and ``rotation_deg`` the object's total rotation; None where an episode does not say.
    """
    rot = ep.extra.get("rotation_deg")
    return {"motion": ep.extra.get("motion"), "rotation_deg": None if rot is None else float(rot)}


def run_episode(spec: RunSpec, episode_id: str) -> dict[str, Any]:
    """Plan, execute and score one episode; always returns a row (never raises for a method's fault)."""
    from h2g_bench.scoring import score_episode
    from h2g_bench.sim.executor import execute

    ds, method, env = _worker_state(spec)
    ep = ds.load(episode_id)
    ep_seed = episode_seed(spec.seed, episode_id)
    ck = checkpoint_hash_of(method)
    row: dict[str, Any] = {
        "key": spec.key(episode_id, ck), "method": spec.name, "checkpoint_hash": ck, "suite": spec.suite,
        "split": spec.split, "episode_id": episode_id, "seed": spec.seed, "episode_seed": ep_seed,
        "object_id": ep.object_id, "category": ep.category, "demonstrator": ep.demonstrator,
        "demonstrator_id": ep.demonstrator_id, "viewpoint": ep.viewpoint, "grasp_type": ep.grasp_type,
        **episode_task_fields(ep), "dataset_hash": ds.hash, "episode_sha256": ds.rows[episode_id]["sha256"],
        "git_commit": code_commit(),
        **{f"version_{k}": v for k, v in versions().items()},
    }
    t0 = time.perf_counter()
    status, error, metrics, arm = "ok", "", None, ""
    timings: dict[str, float] = {}
    plan = None
    try:
        with _time_limit(spec.timeout_s):
            rng = np.random.default_rng(ep_seed)
            try:
                demo = ep if getattr(method, "needs_episode", False) else ds.demo(episode_id)
                plan = method.plan(demo, rng=rng)
                if plan is None:
                    raise PlanError("plan() returned None")
                plan = plan.validate()
            except EpisodeTimeout:
                raise
            except Exception as e:
                status, error = "method_error", f"{type(e).__name__}: {e}"
            timings["plan_s"] = time.perf_counter() - t0
            if status == "ok":
                try:
                    res = execute(env, plan, ep, seed=executor_seed(spec.seed, episode_id))
                    status, error, metrics, arm = res.status, res.error, res.metrics, res.arm
                    timings.update(res.timings)
                    if not np.all(np.isfinite(res.trajectory["object_poses"][-1])):
                        status, error = "sim_error", "object pose became non-finite"
                except EpisodeTimeout:
                    raise
                except Exception as e:
                    status, error = "sim_error", f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}"
    except EpisodeTimeout:
        status, error = "timeout", f"episode exceeded {spec.timeout_s:g} s"
    if metrics is None or status == "sim_error":
        start = ep.arrays["object_pose_start"]
        metrics = score_episode(ep, final_object_pose=start, executed_tcp_positions=np.zeros((0, 3)),
                                executed_grasp_pose=None,
                                planned_grasp_pose=plan.grasp_pose if plan is not None and status != "method_error"
                                else None)
    timings["total_s"] = time.perf_counter() - t0
    row.update(status=status, error=error, arm=arm)
    for k in ("goa_deg", "goa_executed_deg", "success", "ts", "topa_deg", "position_error_m", "dtw_m",
              "table_width", "ik_failures_plan", "object_dropped"):
        v = metrics.get(k)
        if isinstance(v, float | np.floating):
            v = float(v) if math.isfinite(v) else None
        elif isinstance(v, np.bool_ | bool):
            v = bool(v)
        elif isinstance(v, np.integer):
            v = int(v)
        row[k] = v
    row.update({k: round(v, 4) for k, v in timings.items()})
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return row


def _run_episode_star(args: tuple[RunSpec, str]) -> dict[str, Any]:
    return run_episode(*args)


def _worker_init() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    with contextlib.suppress(Exception):
        import torch

        torch.set_num_threads(1)


# ----------------------------------------------------------------------------- run files
def read_rows(path: Path) -> list[dict[str, Any]]:
    """Rows of a run file; a torn last line (a killed writer) is ignored."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def append_row(path: Path, row: dict[str, Any]) -> None:
    line = (json.dumps(row, sort_keys=True) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def _repair(path: Path, rows: list[dict[str, Any]]) -> None:
    """Rewrite a run file with only its complete rows (atomic), dropping a torn tail."""
    from h2g_bench.data.io import atomic_write_text

    atomic_write_text(path, "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))


def run_file(out: Path, spec: RunSpec) -> Path:
    name = f"{spec.name}__{spec.split}__seed{spec.seed}.jsonl"
    return out / spec.suite / name


class RunExistsError(RuntimeError):
    pass


def run(spec: RunSpec, *, episodes: list[str], out: Path, workers: int = 1, executor: str = "local",
        resume: bool = False, overwrite: bool = False, progress: bool = True,
        on_row: Callable[[dict[str, Any]], None] | None = None,
        checkpoint_hash: str | None = None) -> tuple[Path, list[dict[str, Any]]]:
    """Run ``episodes``; with ``resume``, rows already there count as done when they are still valid:
    same episode content (``episode_sha256`` against the manifest) and, when ``checkpoint_hash`` is
    given, the same weights."""
    from tqdm import tqdm

    path = run_file(out, spec)
    path.parent.mkdir(parents=True, exist_ok=True)
    existing = read_rows(path)
    if existing and not (resume or overwrite):
        raise RunExistsError(
            f"{path} already has {len(existing)} rows; pass --resume to finish it or --overwrite to start again")
    if overwrite and path.exists():
        path.unlink()
        existing = []
    if resume and path.exists():
        raw_lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
        from h2g_bench.data.io import Dataset

        ds = Dataset(spec.dataset_root)
        keep, stale = _still_valid(existing, ds, checkpoint_hash)
        if stale:
            # rows of changed episodes or of other weights are set aside (never deleted) and recomputed
            with open(path.with_suffix(".stale.jsonl"), "a") as f:
                f.writelines(json.dumps(r, sort_keys=True) + "\n" for r in stale)
            if progress:
                print(f"[h2g-bench] {len(stale)} rows of {path.name} were computed on other episode contents or "
                      f"another checkpoint: set aside in {path.with_suffix('.stale.jsonl').name}, recomputing")
        keep, upgraded = _add_task_fields(keep, ds)
        if len(raw_lines) != len(existing) or stale or upgraded:
            _repair(path, keep)
        existing = keep
    done = {(r["episode_id"]) for r in existing}
    todo = [e for e in episodes if e not in done]
    rows = list(existing)
    bar = tqdm(total=len(episodes), initial=len(episodes) - len(todo), desc=f"{spec.name} on {spec.suite}/{spec.split}",
               unit="ep", disable=not progress)

    def take(row: dict[str, Any]) -> None:
        append_row(path, row)
        rows.append(row)
        bar.update()
        bar.set_postfix(SR=f"{np.mean([bool(r['success']) for r in rows]):.2f}")
        if on_row:
            on_row(row)

    args = [(spec, e) for e in todo]
    if executor == "ray":
        from h2g_bench.ray_backend import run_on_ray

        for row in run_on_ray(args, workers):
            take(row)
    elif workers <= 1:
        for a in args:
            take(_run_episode_star(a))
    else:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        with ctx.Pool(workers, initializer=_worker_init, maxtasksperchild=50) as pool:
            for row in pool.imap_unordered(_run_episode_star, args):
                take(row)
    bar.close()
    return path, rows


def _add_task_fields(rows: list[dict[str, Any]], ds: Dataset) -> tuple[list[dict[str, Any]], bool]:
    """Rows kept on resume, with the task fields of :func:`episode_task_fields` that rows written before
    they were recorded lack (read from the very episode file the row scored, which resume has checked)."""
    def lacks(r: dict[str, Any]) -> bool:
        return any(k not in r for k in TASK_FIELDS)

    if not any(map(lacks, rows)):
        return rows, False
    return [{**r, **episode_task_fields(ds.load(r["episode_id"]))} if lacks(r) else r for r in rows], True


def _still_valid(rows: list[dict[str, Any]], ds: Dataset,
                 checkpoint_hash: str | None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Split rows into (still valid for the dataset ``ds`` and the weights at hand, stale)."""
    keep, stale = [], []
    for r in rows:
        eid = r.get("episode_id")
        if eid not in ds.rows:
            ok = False
        elif "episode_sha256" in r:
            ok = r["episode_sha256"] == ds.rows[eid]["sha256"]
        else:  # rows from before episode hashes were recorded: valid on the very same dataset only
            ok = bool(ds.hash) and r.get("dataset_hash") == ds.hash
        if checkpoint_hash is not None and r.get("checkpoint_hash") != checkpoint_hash:
            ok = False
        (keep if ok else stale).append(r)
    return keep, stale


def comparable(row: dict[str, Any]) -> dict[str, Any]:
    """A row without its wall-clock and commit fields (what must be identical across reruns and worker counts)."""
    return {k: v for k, v in row.items() if k not in CIRCUMSTANCE_FIELDS}
