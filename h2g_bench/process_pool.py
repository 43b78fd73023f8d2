"""A fault-isolated process pool: no task can hang it, kill it or take other tasks down with it.

``multiprocessing.Pool`` is the wrong tool for running third-party code: a worker that calls
``os._exit`` (what a segfault or an OOM kill looks like from Python), or a result that cannot be
unpickled, leaves ``imap`` waiting forever, and a task that ignores its time limit holds a worker
for good. Here every worker owns one pipe; the parent sends it one task at a time, watches all
pipes with :func:`multiprocessing.connection.wait`, and

* when a worker dies, turns its task into ``on_failure(task, "crashed", why)`` and starts a new worker;
* when a task runs past its deadline (``hard_limit_s`` after the worker said it began the timed part),
  kills the worker (SIGKILL: nothing in the task can catch it) and reports ``"timeout"`` the same way;
* when a worker dies before beginning its first task twice in a row (the task's setup itself kills
  the process, e.g. a method that cannot be loaded), stops with :class:`WorkerStartupError` instead of
  burning every task.

Workers are persistent (they keep whatever state the task function caches, e.g. a loaded model) and
are recycled after ``max_tasks_per_worker`` tasks to bound leaks (:data:`MAX_TASKS_PER_WORKER`). A
recycled worker is told to exit and left to do so while the pool goes on; it is reaped at the end.
Task functions receive a ``begin`` callback and call it, with a small JSON-able payload, when the part
of the task the deadline applies to starts (loading a checkpoint is not counted against an episode's time limit).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable, Hashable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any, NoReturn

SETUP_LIMIT_S = 900.0  # a worker may spend this long before it begins a task (imports, loading a model)
# Tasks before a worker is replaced. A replacement costs about 4 s of one core (its exit, then imports,
# the method's load and its first episode's warm-up; cosmoh2g, 2026-12-24) and loses the compiled scenes,
# so the bound is set above an evaluation split's size (180 test cases): a run recycles no worker. Measured
# growth over a worker's life is small beside the machine's memory: the oracle 390 → 505 MB over 180 test
# episodes, cosmoh2g (DDPM-500, its conditioning memo included) 716 MB after 120. The bound (50 before
# 2026-12-24) is there for plug-in methods that leak.
MAX_TASKS_PER_WORKER = 200


class WorkerStartupError(RuntimeError):
    """Workers die before they can begin any task: nothing can be run this way."""


@dataclass
class _Worker:
    process: Any
    conn: Connection
    task: tuple[int, Any] | None = None
    sent_at: float = 0.0
    began_at: float | None = None
    begin_info: Any = None
    done: int = 0
    group: Hashable = None  # the affinity group of the worker's last task (what it has warm)


def _worker_main(conn: Connection, fn: Callable[..., Any], initializer: Callable[[], None] | None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if initializer is not None:
        initializer()
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            _leave()
        if msg is None:
            _leave()
        i, task = msg

        def begin(info: Any = None, _i: int = i) -> None:
            conn.send(("begin", _i, info))

        try:
            result = fn(task, begin)
        except BaseException as e:  # noqa: BLE001 — a task must never take its worker down silently
            conn.send(("error", i, f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=5)}"))
            continue
        try:
            conn.send(("done", i, result))
        except Exception as e:  # an unpicklable result: report it instead of dying mid-send
            conn.send(("error", i, f"result could not be sent to the parent: {type(e).__name__}: {e}"))


def _leave() -> NoReturn:
    """End a worker without the interpreter's teardown: a worker keeps nothing that needs it (results
    went through the pipe, files are the parent's), and finalising torch's and MuJoCo's modules took
    about a second of a core per worker at every run's end."""
    with contextlib.suppress(Exception):
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(0)


def run_isolated(fn: Callable[[Any, Callable[[Any], None]], Any], tasks: Iterable[Any], *, workers: int,
                 hard_limit_s: float, on_failure: Callable[[Any, str, str, Any], Any],
                 initializer: Callable[[], None] | None = None, max_tasks_per_worker: int = MAX_TASKS_PER_WORKER,
                 poll_s: float = 0.5, affinity: Callable[[Any], Hashable] | None = None) -> Iterator[Any]:
    """Run ``fn(task, begin)`` for every task on ``workers`` processes; yield results as they finish.

    ``on_failure(task, status, message, begin_info)`` builds the result of a task whose worker died
    (``"crashed"``), overran ``hard_limit_s`` (``"timeout"``) or raised past ``fn`` (``"crashed"``:
    ``fn`` is expected to turn its own errors into results). ``begin_info`` is what the task passed to
    ``begin`` (None if it never began). Results come in completion order.

    ``affinity(task)`` names a task's group (the runner: its object, whose compiled scene a worker
    keeps). A free worker takes the next task of its own last group, else the first task of a group no
    other worker holds, else the next task: each object's scene is built by one worker, not by all.
    """
    pool = _Pool(fn, deque(enumerate(tasks)), workers, hard_limit_s, on_failure, initializer, max_tasks_per_worker,
                 affinity)
    try:
        while pool.queue or pool.busy():
            pool.fill()
            busy = pool.busy()
            ready = wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=poll_s)
            for w in busy:
                yield from pool.check(w, ready, time.monotonic())
    finally:
        pool.close()


class _Pool:
    """The workers of one :func:`run_isolated` call and what each is doing."""

    def __init__(self, fn, queue: deque, size: int, hard_limit_s: float, on_failure, initializer,
                 max_tasks: int, affinity: Callable[[Any], Hashable] | None = None):
        self.fn, self.queue, self.size, self.hard_limit_s = fn, queue, size, hard_limit_s
        self.on_failure, self.initializer, self.max_tasks = on_failure, initializer, max_tasks
        self.affinity = affinity
        self.ctx = mp.get_context("spawn")
        self.workers: list[_Worker] = []
        self.retired: list[_Worker] = []  # told to exit after their last task, reaped by close()
        self.startup_deaths = 0

    def busy(self) -> list[_Worker]:
        return [w for w in self.workers if w.task is not None]

    def fill(self) -> None:
        """Start workers up to the pool size and give every idle one the next task."""
        while self.queue and len(self.workers) < self.size:
            parent, child = self.ctx.Pipe()
            p = self.ctx.Process(target=_worker_main, args=(child, self.fn, self.initializer), daemon=True)
            p.start()
            child.close()
            self.workers.append(_Worker(process=p, conn=parent))
        for w in self.workers:
            if w.task is None and self.queue:
                w.task = self._next_task(w)
                w.sent_at, w.began_at, w.begin_info = time.monotonic(), None, None
                w.conn.send(w.task)

    def _next_task(self, w: _Worker) -> tuple[int, Any]:
        if self.affinity is None:
            return self.queue.popleft()
        groups = [self.affinity(t) for _i, t in self.queue]
        held = {o.group for o in self.workers if o is not w}
        pick = next((k for k, g in enumerate(groups) if g == w.group), None)
        if pick is None:
            pick = next((k for k, g in enumerate(groups) if g not in held), 0)
        task = self.queue[pick]
        del self.queue[pick]
        w.group = groups[pick]
        return task

    def check(self, w: _Worker, ready: list, now: float) -> Iterator[Any]:
        """Whatever one busy worker has to say (a message, its death, an overrun), as results."""
        if w.conn in ready:
            try:
                kind, _i, payload = w.conn.recv()
            except (EOFError, OSError):
                yield self.fail(w, "crashed", f"worker process died (exit code {_exitcode(w)})")
                return
            if kind == "begin":
                w.began_at, w.begin_info = now, payload
                return
            task, w.task = w.task, None
            w.done += 1
            self.startup_deaths = 0
            yield payload if kind == "done" else self.on_failure(task[1], "crashed", payload, w.begin_info)
            if w.done >= self.max_tasks:
                self.retire(w)  # recycled: bounds whatever a long-lived worker leaks
        elif w.process.sentinel in ready and not w.conn.poll():
            yield self.fail(w, "crashed", f"worker process died (exit code {_exitcode(w)})")
        elif w.began_at is not None and now - w.began_at > self.hard_limit_s:
            yield self.fail(w, "timeout", f"killed after {self.hard_limit_s:g} s (the task ignored its time limit)")
        elif w.began_at is None and now - w.sent_at > SETUP_LIMIT_S:
            yield self.fail(w, "timeout", f"killed after {SETUP_LIMIT_S:g} s of setup without beginning")

    def fail(self, w: _Worker, status: str, message: str) -> Any:
        """The result of the task a worker was killed or died on; the worker is gone afterwards."""
        assert w.task is not None
        if w.began_at is None and w.done == 0 and status == "crashed":
            self.startup_deaths += 1
            if self.startup_deaths >= 2:
                raise WorkerStartupError(f"worker processes die before beginning a task ({message}); "
                                         "the task's setup (e.g. loading the method) kills the process")
        out = self.on_failure(w.task[1], status, message, w.begin_info)
        self.stop(w, kill=True)
        return out

    def stop(self, w: _Worker, kill: bool = False) -> None:
        with contextlib.suppress(Exception):
            if kill:
                w.process.kill()
            else:
                w.conn.send(None)
        _reap(w)
        self.workers.remove(w)

    def retire(self, w: _Worker) -> None:
        """Tell an idle worker to exit and let it, without waiting: its exit (Python's teardown, about a
        second with torch loaded) overlaps the other workers' tasks and its replacement's start."""
        with contextlib.suppress(Exception):
            w.conn.send(None)
        self.workers.remove(w)
        self.retired.append(w)

    def close(self) -> None:
        for w in list(self.workers):
            if w.task is None:  # idle: ask it to exit, as retire() does, and reap it with the others
                self.retire(w)
            else:
                self.stop(w, kill=True)
        for w in self.retired:  # they exit in parallel: the slowest one's time, not the sum
            _reap(w)
        self.retired.clear()


def _reap(w: _Worker) -> None:
    """Wait for a worker told to exit (or killed), killing it if it has not within 5 s; close its pipe."""
    w.process.join(timeout=5)
    if w.process.is_alive():
        w.process.kill()
        w.process.join()
    w.conn.close()


def _exitcode(w: _Worker) -> Any:
    w.process.join(timeout=2)
    code = w.process.exitcode
    if code is not None and code < 0:
        with contextlib.suppress(ValueError):
            return f"{code}, {signal.Signals(-code).name}"
    return code


def single_threaded() -> None:
    """A worker process's initialiser: one thread for OpenMP and torch, because the processes are the
    parallelism (n workers × n threads on n cores would oversubscribe them).

    torch is not imported for it: a method that needs torch imports it later, and torch then takes its
    thread count from OMP_NUM_THREADS (a test checks it is 1); a worker of a method without torch (the
    oracle, noop, retargeting, generation) saves ~2 s of imports and ~1 s of teardown."""
    os.environ["OMP_NUM_THREADS"] = "1"
    if "torch" in sys.modules:  # already loaded (a fork of a process that had it): its pool is set up
        with contextlib.suppress(Exception):
            sys.modules["torch"].set_num_threads(1)

