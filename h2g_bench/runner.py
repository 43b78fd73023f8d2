"""``h2g-bench run``: plan, execute and score every episode of a split, resumably and in parallel.

The unit of work is one episode, keyed by (method, checkpoint hash, suite, split, episode, seed[,
settings]); its seed is derived from the run seed and the episode id, so results do not depend on the
worker count or the order in which workers finish. Each finished unit appends one JSON line to the
run file (:mod:`h2g_bench.run_files`); ``--resume`` keeps rows that are still valid, so a killed run
never loses or duplicates work.

**Statuses.** ``ok`` and ``ik_failure`` (the arm could not follow more than a quarter of the plan
steps) are *executed* rows: the plan ran to its end and SR/TOPA/TS score the real final state.
Every other status is a failure whatever the object's position (``success`` is always False):
``method_error`` (the method raised, called ``sys.exit``, returned None, NaN or an empty plan),
``timeout`` (planning + execution over ``--timeout``), ``sim_error`` (the simulator failed),
``crashed`` (the worker process died: a segfault, ``os._exit``, an OOM kill), ``data_error`` (the
episode's file or mesh is unreadable or differs from its manifest hash). Their TOPA / position error
/ TS describe what actually happened: the state where execution stopped, or the start pose where the
plan never ran (TS 0); a ``data_error`` row has no metrics. A no-op whose object starts near its
target therefore cannot score a success by failing.

**Isolation.** Episodes run in worker processes (:mod:`h2g_bench.process_pool`, also for
``--workers 1``): a worker that dies becomes a ``crashed`` row and is replaced; the time limit is a
``BaseException`` re-raised every second (a method's ``except Exception`` cannot swallow it), backed
by a SIGKILL from the parent :data:`KILL_GRACE_S` later. ``executor="inline"`` runs in the caller's
process for debugging (no isolation).

**Privileged access.** A method that declares ``privileged = True`` (only ``oracle`` ships so) gets a
private copy of the full Episode (paired gripper trajectory, ``truth/*``); every row records
``privileged``, and the leaderboard marks such rows. Everyone else gets a read-only Demo that shares
no memory with the episode the env scores.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import math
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
from h2g_bench.numeric_platform import numeric_platform
from h2g_bench.plan import PlanError
from h2g_bench.run_files import (
    RunFileError,  # noqa: F401  (re-exported: callers catch it from here)
    RunLockedError,  # noqa: F401
    append_row,
    read_rows,  # noqa: F401  (re-exported)
    read_rows_and_tail,
    rewrite_rows,
    run_lock,
    set_aside,
    stale_path,
)
from h2g_bench.scoring import EXECUTED_STATUSES, STATUSES  # noqa: F401  (STATUSES re-exported)
from h2g_bench.seeding import DEFAULT_RUN_SEED, episode_seed, executor_seed  # noqa: F401  (re-exported)
from h2g_bench.vcs import code_commit

if TYPE_CHECKING:
    from h2g_bench.data.io import Dataset

TIMING_FIELDS = ("plan_s", "arm_s", "reset_s", "sim_s", "score_s", "total_s", "finished_at")
# Where and when a row was computed, not what it says: a rerun on a later commit that leaves the
# numbers unchanged is the same result (``code_commit`` flags edited code for a reader, not for equality).
# ``numeric_platform`` (h2g_bench.numeric_platform) says which bits to expect on a rerun; it is where,
# not what, so two platforms computing the same numbers give the same result.
CIRCUMSTANCE_FIELDS = TIMING_FIELDS + ("git_commit", "numeric_platform")
METRIC_FIELDS = ("goa_deg", "goa_executed_deg", "success", "ts", "topa_deg", "position_error_m", "dtw_m",
                 "table_width", "ik_failures_plan", "object_dropped")
KILL_GRACE_S = 20.0  # the parent kills a worker this long after an episode's --timeout
EXECUTORS = ("local", "inline", "ray")

class EpisodeTimeout(BaseException):
    """The episode's time is up. A BaseException, so a method's ``except Exception`` cannot swallow it."""


@dataclass(frozen=True)
class RunSpec:
    method: str
    suite: str
    split: str
    seed: int = DEFAULT_RUN_SEED
    checkpoint: str | None = None
    dataset_root: str = ""
    timeout_s: float = 300.0
    method_kwargs: dict[str, Any] = field(default_factory=dict)  # inference settings, e.g. {"sampler": "ddim"}
    label: str = ""  # the name rows and files carry (default: the method); needed when method_kwargs are set

    @property
    def name(self) -> str:
        return self.label or self.method

    @property
    def settings(self) -> dict[str, Any]:
        return dict(sorted(self.method_kwargs.items()))

    def key(self, episode_id: str, checkpoint_hash: str) -> str:
        parts = [self.name, checkpoint_hash, self.suite, self.split, episode_id, str(self.seed)]
        if self.method_kwargs:  # settings are part of what was measured (absent: the method's defaults)
            parts.append(json.dumps(self.settings, sort_keys=True, separators=(",", ":")))
        return "|".join(parts)


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    import mujoco

    return {"h2g_bench": __version__, "mujoco": mujoco.__version__, "python": platform.python_version()}


@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """SIGALRM limit, re-raised every second until the block exits (main thread of a process, Unix).

    Where SIGALRM is unavailable (another thread) the block runs unlimited; the worker pool's kill
    still bounds it.
    """
    if seconds <= 0 or not hasattr(signal, "setitimer"):
        yield
        return
    try:
        old = signal.signal(signal.SIGALRM, _raise_timeout)
    except ValueError:  # not the main thread
        yield
        return
    signal.setitimer(signal.ITIMER_REAL, seconds, 1.0)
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
        from h2g_bench.registry import is_closed_loop, is_privileged

        ds = Dataset(spec.dataset_root)
        method = make_method(spec.method, spec.checkpoint, **spec.method_kwargs)
        env_kw = ({"control_mode": method.control_mode, "obs_mode": method.obs_mode,
                   "privileged_target": is_privileged(method)} if is_closed_loop(method) else {})
        _WORKER.update(key=key, dataset=ds, method=method, env=PlaceEnv(dataset=ds, **env_kw))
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


EPISODE_FIELDS = ("object_id", "category", "demonstrator", "demonstrator_id", "viewpoint", "grasp_type")


def _base_row(spec: RunSpec, ds: Dataset, episode_id: str, ck: str, privileged: bool, ep: Any) -> dict[str, Any]:
    """Everything a row says about what was run, before anything was run.

    From the episode when it loaded, else from its manifest row (a ``data_error``: the file is bad).
    """
    man = ds.rows[episode_id]
    about = ({k: ep.attrs[k] for k in EPISODE_FIELDS} | episode_task_fields(ep) if ep is not None else
             {k: man.get(k) for k in EPISODE_FIELDS} | {"motion": None, "rotation_deg": None})
    return {
        "key": spec.key(episode_id, ck), "method": spec.name, "checkpoint_hash": ck, "suite": spec.suite,
        "split": spec.split, "episode_id": episode_id, "seed": spec.seed,
        "episode_seed": episode_seed(spec.seed, episode_id), "privileged": bool(privileged),
        "settings": spec.settings, **about, "dataset_hash": ds.hash, "episode_sha256": man["sha256"],
        "git_commit": code_commit(), **{f"version_{k}": v for k, v in versions().items()},
        "numeric_platform": numeric_platform(),
    }


def _unexecuted_metrics(ep: Any, plan: Any) -> dict[str, Any]:
    """Metrics of an episode whose plan never ran: the object rests at its start (TS 0), not a success."""
    from h2g_bench.scoring import score_episode

    m = score_episode(ep, final_object_pose=ep.start_pose, executed_tcp_positions=np.zeros((0, 3)),
                      executed_grasp_pose=None, planned_grasp_pose=None if plan is None else plan.grasp_pose)
    return m | {"success": False}


def _stopped_metrics(env: Any, ep: Any, plan: Any) -> dict[str, Any]:
    """Metrics of an execution cut short (timeout, simulator error): the state where it stopped.

    The env's scene may still hold the previous episode if the cut came before ``reset``; then the plan
    never ran. A non-finite final pose (a simulator blow-up) is replaced by the last finite one.
    """
    base = env.unwrapped
    if base.episode_id != ep.id:
        return _unexecuted_metrics(ep, plan)
    poses = base.trajectory()["object_poses"]
    finite = np.flatnonzero(np.isfinite(poses).all(axis=(1, 2)))
    if not len(finite):  # nothing recorded yet, or nothing finite
        return _unexecuted_metrics(ep, plan)
    m = base.episode_metrics(planned_grasp_pose=None if plan is None else plan.grasp_pose,
                             final_object_pose=poses[finite[-1]])
    return m | {"success": False}


def _method_input(method: Any, ds: Dataset, ep: Any):
    """What the method may see: a private copy of the Episode if privileged, else a read-only Demo."""
    from h2g_bench.registry import is_privileged

    if is_privileged(method):
        return copy.deepcopy(ep)
    return ep.to_demo(ds.mesh(ep.object_id))


def run_episode(spec: RunSpec, episode_id: str, begin: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """Plan, execute and score one episode; always returns a row (never raises for a method's or a file's fault).

    ``begin`` (from the worker pool) is told when the time-limited part starts, with what the parent
    needs to write this episode's row itself should the worker die.
    """
    from h2g_bench.data.meshes import MeshError
    from h2g_bench.data.schema import DatasetError
    from h2g_bench.registry import is_closed_loop, is_privileged
    from h2g_bench.sim.executor import execute

    ds, method, env = _worker_state(spec)
    ck, privileged = checkpoint_hash_of(method), is_privileged(method)
    if begin is not None:
        begin({"checkpoint_hash": ck, "privileged": privileged})
    t0 = time.perf_counter()
    status, error, metrics, arm = "ok", "", None, ""
    timings: dict[str, float] = {}
    ep = plan = None
    try:
        with _time_limit(spec.timeout_s):
            try:
                ep = ds.load(episode_id, verify=True)
                demo = _method_input(method, ds, ep)
            except (DatasetError, MeshError) as e:
                status, error = "data_error", f"{type(e).__name__}: {e}"
            if status == "ok" and is_closed_loop(method):
                status, error, metrics, arm = _run_closed_loop(method, demo, env, ep, spec, timings, t0)
            elif status == "ok":
                try:
                    plan = method.plan(demo, rng=np.random.default_rng(episode_seed(spec.seed, episode_id)))
                    if plan is None:
                        raise PlanError("plan() returned None")
                    plan = plan.validate()
                except (Exception, SystemExit) as e:
                    status, error, plan = "method_error", f"{type(e).__name__}: {e}", None
                timings["plan_s"] = time.perf_counter() - t0
            if status == "ok" and plan is not None:
                try:
                    res = execute(env, plan, ep, seed=executor_seed(spec.seed, episode_id))
                    status, error, metrics, arm = res.status, res.error, res.metrics, res.arm
                    timings.update(res.timings)
                    if not np.all(np.isfinite(res.trajectory["object_poses"][-1])):
                        status, error, metrics = "sim_error", "object pose became non-finite", None
                except Exception as e:
                    status, error = "sim_error", f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}"
    except EpisodeTimeout:
        status, error = "timeout", f"episode exceeded {spec.timeout_s:g} s"
    if status == "data_error":
        metrics = None  # no trustworthy episode to score against
    elif ep is not None and (metrics is None or status not in EXECUTED_STATUSES):
        stopped = status in ("timeout", "sim_error") or (status == "method_error" and is_closed_loop(method))
        metrics = _stopped_metrics(env, ep, plan) if stopped else _unexecuted_metrics(ep, plan)
    timings["total_s"] = time.perf_counter() - t0
    return make_row(spec, ds, episode_id, ck, privileged, ep, status=status, error=error, metrics=metrics, arm=arm,
                    timings=timings)


def make_row(spec: RunSpec, ds: Dataset, episode_id: str, ck: str, privileged: bool, ep: Any, *, status: str,
             error: str, metrics: dict[str, Any] | None, arm: str, timings: dict[str, float]) -> dict[str, Any]:
    """A result row from an episode's settled outcome (the serial and the vector paths both end here)."""
    row = _base_row(spec, ds, episode_id, ck, privileged, ep)
    row.update(status=status, error=error, arm=arm, **_metric_fields(metrics or {"success": False}))
    row.update({k: round(v, 4) for k, v in timings.items()})
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return row


def _run_closed_loop(policy: Any, demo: Any, env: Any, ep: Any, spec: RunSpec, timings: dict[str, float],
                     t0: float) -> tuple[str, str, dict[str, Any] | None, str]:
    """One episode of a closed-loop policy: (status, error, metrics, arm). A policy error stops the
    episode where it is (scored there, never a success); the env ends it (off the table, 600 steps)."""
    rng = np.random.default_rng(episode_seed(spec.seed, ep.id))
    try:
        policy.reset(demo, rng=rng)
        arm = getattr(policy, "arm", "auto") or "auto"
    except (Exception, SystemExit) as e:
        return "method_error", f"{type(e).__name__}: {e}", None, ""
    timings["plan_s"] = time.perf_counter() - t0
    obs, info = env.reset(seed=executor_seed(spec.seed, ep.id), options={"episode": ep, "arm": arm})
    t_reset = time.perf_counter()
    base = env.unwrapped
    while True:
        try:
            action = policy.act(obs)
        except (Exception, SystemExit) as e:
            return "method_error", f"{type(e).__name__} in act(): {e}", None, base.arm
        try:
            obs, _r, terminated, truncated, _info = env.step(action)
        except ValueError as e:  # a malformed action (shape, NaN): the policy's fault
            return "method_error", f"invalid action: {e}", None, base.arm
        except Exception as e:  # the simulator's fault, as in the planning path
            return "sim_error", f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}", None, base.arm
        if terminated or truncated:
            break
    status, error, metrics = closed_loop_outcome(base, bool(terminated))
    if status == "ok":
        timings.update(reset_s=t_reset - timings["plan_s"] - t0, sim_s=time.perf_counter() - t_reset)
    return status, error, metrics, base.arm


def closed_loop_outcome(base: Any, terminated: bool) -> tuple[str, str, dict[str, Any] | None]:
    """(status, error, metrics) of a closed-loop episode the env ended (``terminated``: off the table;
    else the step limit). GOA is the executed grasp's: a policy plans none ahead."""
    if not np.all(np.isfinite(base.sim.object_pose())):
        return "sim_error", "object pose became non-finite", None
    metrics = base.episode_metrics(planned_grasp_pose=base._grasp_pose)
    metrics["object_dropped"] = terminated
    return "ok", "", metrics


def _metric_fields(metrics: dict[str, Any]) -> dict[str, Any]:
    """The row's metric fields as plain JSON values (non-finite floats become null)."""
    out: dict[str, Any] = {}
    for k in METRIC_FIELDS:
        v = metrics.get(k)
        if isinstance(v, float | np.floating):
            v = float(v) if math.isfinite(v) else None
        elif isinstance(v, np.bool_ | bool):
            v = bool(v)
        elif isinstance(v, np.integer):
            v = int(v)
        out[k] = v
    return out


def failure_row(spec: RunSpec, episode_id: str, status: str, error: str, *, checkpoint_hash: str,
                privileged: bool) -> dict[str, Any]:
    """The row of an episode whose worker died or was killed, written by the parent (nothing of the
    execution survives, so it is scored as not executed)."""
    from h2g_bench.data.io import Dataset
    from h2g_bench.data.schema import DatasetError

    ds = Dataset(spec.dataset_root)
    try:
        ep = ds.load(episode_id, verify=True)
    except DatasetError:
        ep = None
    row = _base_row(spec, ds, episode_id, checkpoint_hash, privileged, ep)
    metrics = _unexecuted_metrics(ep, None) if ep is not None else {"success": False}
    row.update(status=status, error=error, arm="", **_metric_fields(metrics))
    row["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return row


def _pool_task(task: tuple[RunSpec, str], begin: Callable[[Any], None]) -> dict[str, Any]:
    spec, episode_id = task
    return run_episode(spec, episode_id, begin)


# ----------------------------------------------------------------------------- run files
def run_file(out: Path, spec: RunSpec) -> Path:
    name = f"{spec.name}__{spec.split}__seed{spec.seed}.jsonl"
    return out / spec.suite / name


class RunExistsError(RuntimeError):
    pass


def run(spec: RunSpec, *, episodes: list[str], out: Path, workers: int = 1, executor: str = "local",
        resume: bool = False, overwrite: bool = False, progress: bool = True,
        on_row: Callable[[dict[str, Any]], None] | None = None,
        checkpoint_hash: str | None = None,
        source: Callable[[list[str]], Iterator[dict[str, Any]]] | None = None) -> tuple[Path, list[dict[str, Any]]]:
    """Run ``episodes``; with ``resume``, rows already there count as done when they are still valid:
    same episode file content (hashed on disk), same settings and, when ``checkpoint_hash`` is given,
    the same weights. One run at a time may write a run file (a lock). ``source`` (episodes to do →
    their rows) replaces the worker pool, e.g. :func:`h2g_bench.vector_runner.run_vector`'s vector env."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor '{executor}'; known: {', '.join(EXECUTORS)}")
    path = run_file(out, spec)
    path.parent.mkdir(parents=True, exist_ok=True)
    with run_lock(path):
        rows = _prepare(path, spec, resume=resume, overwrite=overwrite, progress=progress,
                        checkpoint_hash=checkpoint_hash)
        _execute(spec, path, rows, episodes, workers=workers, executor=executor, progress=progress, on_row=on_row,
                 checkpoint_hash=checkpoint_hash, source=source)
    return path, rows


def _prepare(path: Path, spec: RunSpec, *, resume: bool, overwrite: bool, progress: bool,
             checkpoint_hash: str | None) -> list[dict[str, Any]]:
    """The rows of ``path`` that stand (after --overwrite / --resume); the file is left holding exactly them."""
    existing, torn = read_rows_and_tail(path)
    if existing and not (resume or overwrite):
        raise RunExistsError(
            f"{path} already has {len(existing)} rows; pass --resume to finish it or --overwrite to start again")
    if overwrite:
        if path.exists():
            path.unlink()
        return []
    if not resume or not path.exists():
        return existing
    from h2g_bench.data.io import Dataset

    ds = Dataset(spec.dataset_root)
    keep, stale = _still_valid(existing, ds, spec, checkpoint_hash)
    if stale:
        set_aside(path, stale)  # rows of changed episodes, other weights or settings: kept, never read as results
        if progress:
            print(f"[h2g-bench] {len(stale)} rows of {path.name} were computed on other episode contents, another "
                  f"checkpoint or other settings: set aside in {stale_path(path).name}, recomputing")
    keep, upgraded = _upgrade_rows(keep, ds, spec)
    if torn or stale or upgraded:
        rewrite_rows(path, keep)
    return keep


def _execute(spec: RunSpec, path: Path, rows: list[dict[str, Any]], episodes: list[str], *, workers: int,
             executor: str, progress: bool, on_row: Callable[[dict[str, Any]], None] | None,
             checkpoint_hash: str | None, source: Callable[[list[str]], Iterator[dict[str, Any]]] | None = None) -> None:
    from tqdm import tqdm

    done = {r["episode_id"] for r in rows}
    todo = [e for e in episodes if e not in done]
    bar = tqdm(total=len(episodes), initial=len(episodes) - len(todo), desc=f"{spec.name} on {spec.suite}/{spec.split}",
               unit="ep", disable=not progress)

    def take(row: dict[str, Any]) -> None:
        append_row(path, row)
        rows.append(row)
        bar.update()
        bar.set_postfix(SR=f"{np.mean([bool(r['success']) for r in rows]):.2f}")
        if on_row:
            on_row(row)

    try:
        rows_in = source(todo) if source is not None else _rows(spec, todo, workers=workers, executor=executor,
                                                                checkpoint_hash=checkpoint_hash)
        for row in rows_in:
            take(row)
    finally:
        bar.close()


def _rows(spec: RunSpec, todo: list[str], *, workers: int, executor: str,
          checkpoint_hash: str | None) -> Iterator[dict[str, Any]]:
    from h2g_bench.registry import get_method_class, is_privileged

    privileged = is_privileged(get_method_class(spec.method))

    def on_failure(episode_id: str, status: str, message: str, begin_info: Any) -> dict[str, Any]:
        info = begin_info or {}
        return failure_row(spec, episode_id, status, message,
                           checkpoint_hash=info.get("checkpoint_hash", checkpoint_hash or ""),
                           privileged=info.get("privileged", privileged))

    if executor == "inline":
        yield from (run_episode(spec, e) for e in todo)
    elif executor == "ray":
        from h2g_bench.ray_backend import run_on_ray

        yield from run_on_ray(_pool_task, [(spec, e) for e in todo], workers,
                              on_failure=lambda task, status, msg: on_failure(task[1], status, msg, None))
    else:
        from h2g_bench.data.io import Dataset
        from h2g_bench.process_pool import run_isolated, single_threaded

        objects = {e: r.get("object_id", e) for e, r in Dataset(spec.dataset_root).rows.items()}
        yield from run_isolated(_pool_task, [(spec, e) for e in todo], workers=max(1, workers),
                                hard_limit_s=spec.timeout_s + KILL_GRACE_S if spec.timeout_s > 0 else math.inf,
                                on_failure=lambda task, status, msg, info: on_failure(task[1], status, msg, info),
                                initializer=single_threaded, affinity=lambda task: objects.get(task[1], task[1]))


UPGRADED_FIELDS = (*TASK_FIELDS, "privileged", "settings")


def upgrade_row(row: dict[str, Any], *, privileged: bool, settings: dict[str, Any]) -> dict[str, Any]:
    """A row of an earlier version in today's form, where that is exact without recomputing.

    ``privileged`` is the method's declaration and ``settings`` those its run was made with (a legacy
    row only records them in its label); a key gains the settings as :meth:`RunSpec.key` writes it. A
    row that never executed its plan but says ``success: true`` (the old rule scored failures as if
    the object had stayed put) becomes a failure: nothing else about it changes, because nothing ran.
    """
    r = dict(row)
    r.setdefault("privileged", bool(privileged))
    if "settings" not in r:
        r["settings"] = dict(sorted(settings.items()))
        if settings:
            r["key"] += "|" + json.dumps(r["settings"], sort_keys=True, separators=(",", ":"))
    if r.get("status") not in EXECUTED_STATUSES and r.get("success"):
        r["success"] = False
    return r


def _upgrade_rows(rows: list[dict[str, Any]], ds: Dataset, spec: RunSpec) -> tuple[list[dict[str, Any]], bool]:
    """Rows kept on resume, upgraded by :func:`upgrade_row`, with the task fields of
    :func:`episode_task_fields` filled from the very episode file the row scored (resume has checked it)."""
    from h2g_bench.registry import get_method_class, is_privileged

    privileged = is_privileged(get_method_class(spec.method))
    out = []
    for r in rows:
        new = upgrade_row(r, privileged=privileged, settings=spec.settings)
        if any(k not in new for k in TASK_FIELDS):
            new.update(episode_task_fields(ds.load(new["episode_id"])))
        out.append(new)
    return out, out != rows


def _still_valid(rows: list[dict[str, Any]], ds: Dataset, spec: RunSpec,
                 checkpoint_hash: str | None) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Split rows into (still valid for the files of ``ds``, the weights and the settings at hand, stale).

    Compared is the hash of each episode file as it is on disk now, not the manifest's claim: a file
    that changed under an unchanged manifest must be recomputed (and is then refused as a data_error).
    Rows from before ``settings`` were recorded are only the defaults' rows when their run had no
    label (``--set`` needed one), so a labelled legacy run is recomputed.
    """
    from h2g_bench.data.io import sha256_file

    on_disk: dict[str, str | None] = {}

    def file_hash(eid: str) -> str | None:
        if eid not in on_disk:
            p = ds.episode_path(eid)
            on_disk[eid] = sha256_file(p) if p.exists() else None
        return on_disk[eid]

    keep, stale = [], []
    for r in rows:
        eid = r.get("episode_id")
        if eid not in ds.rows:
            ok = False
        elif "episode_sha256" in r:
            ok = r["episode_sha256"] == ds.rows[eid]["sha256"] == file_hash(eid)
        else:  # rows from before episode hashes were recorded: valid on the very same dataset only
            ok = bool(ds.hash) and r.get("dataset_hash") == ds.hash
        if checkpoint_hash is not None and r.get("checkpoint_hash") != checkpoint_hash:
            ok = False
        if "privileged" not in r and r.get("status") in ("timeout", "sim_error"):
            ok = False  # scored at the start pose by an earlier version; today's scores where it stopped
        if "settings" in r:
            ok = ok and r["settings"] == spec.settings
        else:
            ok = ok and not spec.settings and spec.name == spec.method
        (keep if ok else stale).append(r)
    return keep, stale


def comparable(row: dict[str, Any]) -> dict[str, Any]:
    """A row without its wall-clock and commit fields (what must be identical across reruns and worker counts)."""
    return {k: v for k, v in row.items() if k not in CIRCUMSTANCE_FIELDS}
