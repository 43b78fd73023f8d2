"""The shared position pipeline's cost per plan, and what Eq. 5's stalled-IK early stop changes (issue 21
item 4). Prints a table; not a test.

A method is run on the first ``--limit`` test episodes with every call of
:func:`~h2g_bench.methods.common.position.finalize_plan` recorded (its poses, timestamps and a copy of the
generator it was given). Each recorded call is then replayed ``--repeats`` times with the early stop off
(``stall_iters=0``; the calls are recorded so) and at ``--stall``, the two settings alternating so that drift in the
machine's speed lands on both. The table gives seconds per plan and how many plans the early stop moved
(largest change of a TCP position); the replay at 0 must give the recorded plan, bit for bit.

    python benchmarks/position_pipeline.py --method computed --limit 20
    python benchmarks/position_pipeline.py --method cosmoh2g --set sampler=ddim --set sample_steps=10
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import contextlib
import copy
import importlib
import time
from collections.abc import Iterator

import numpy as np

import h2g_bench.methods.common.position as position
from h2g_bench.data.io import Dataset
from h2g_bench.learning.fit import parse_overrides
from h2g_bench.registry import make_method
from h2g_bench.synth.suites import ensure_suite

# the modules that call finalize_plan by the name they imported
CALLERS = ("h2g_bench.learning.sequence_method", "h2g_bench.methods.computed", "h2g_bench.methods.mimicfunc",
           "h2g_bench.methods.flowaction3d")


@contextlib.contextmanager
def stall_set(stall: int) -> Iterator[None]:
    """The pipeline's early stop at ``stall`` inside the block, restored after."""
    default, position.IK_STALL_ITERS = position.IK_STALL_ITERS, stall
    try:
        yield
    finally:
        position.IK_STALL_ITERS = default


def record(method: str, checkpoint: str | None, settings: dict, suite: str, revision: int | None,
           limit: int) -> list[tuple]:
    """(poses, timestamps, rng copy, info, plan) of every finalize_plan call of ``limit`` plans."""
    calls: list[tuple] = []
    original = position.finalize_plan

    def recording(poses, timestamps, rng, info=None):
        state = copy.deepcopy(rng)
        plan = original(poses, timestamps, rng, info)
        calls.append((np.array(poses), np.array(timestamps), state, info, plan))
        return plan

    for name in CALLERS:
        mod = importlib.import_module(name)
        if getattr(mod, "finalize_plan", None) is original:
            mod.finalize_plan = recording
    m = make_method(method, checkpoint, **settings)
    ds = Dataset(ensure_suite(suite, revision=revision))
    with stall_set(0):
        for eid in ds.episode_ids("test", include_flagged=False)[:limit]:
            m.plan(ds.demo(eid), rng=np.random.default_rng(0))
    return calls


def replay(call: tuple, stall: int) -> tuple[float, np.ndarray]:
    poses, ts, state, info, _ = call
    with stall_set(stall):
        t = time.perf_counter()
        plan = position.finalize_plan(poses, ts, copy.deepcopy(state), info)
        return time.perf_counter() - t, plan.poses


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--method", default="computed")
    ap.add_argument("--checkpoint")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="an inference setting")
    ap.add_argument("--suite", default="mini")
    ap.add_argument("--revision", type=int, help="generator revision (default: the current one)")
    ap.add_argument("--limit", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stall", type=int, default=10)
    a = ap.parse_args()
    calls = record(a.method, a.checkpoint, parse_overrides(a.set), a.suite, a.revision, a.limit)
    times = {0: [], a.stall: []}
    moved = []
    for call in calls:
        best = {}
        for _ in range(a.repeats):
            for stall in (0, a.stall):
                sec, poses = replay(call, stall)
                best[stall] = min(best.get(stall, np.inf), sec)
                if stall == 0 and not np.array_equal(poses, call[4].poses):
                    raise SystemExit("a replay without the early stop differs from the recorded plan")
                if stall:
                    moved.append(float(np.abs(poses[:, :3, 3] - call[4].poses[:, :3, 3]).max()))
        for stall, sec in best.items():
            times[stall].append(sec)
    print(f"{a.method} {' '.join(a.set)}: {len(calls)} plans of {a.suite}/test, best of {a.repeats} "
          f"(seconds per plan in finalize_plan)")
    print(f"{'stall_iters':>11s} {'mean':>7s} {'median':>7s} {'max':>7s}")
    for stall, sec in times.items():
        print(f"{stall:11d} {np.mean(sec):7.3f} {np.median(sec):7.3f} {np.max(sec):7.3f}")
    per_plan = np.array(moved).reshape(len(calls), a.repeats).max(axis=1) if calls else np.zeros(0)
    print(f"plans moved by the early stop: {(per_plan > 1e-9).sum()} of {len(calls)}; "
          f"largest TCP position change {per_plan.max(initial=0.0) * 1000:.1f} mm")


if __name__ == "__main__":
    main()
