"""Optional Ray backend: the same per-episode work units as the local pool, on a Ray cluster.

``pip install h2g-bench[ray]``; ``h2g-bench run --executor ray`` connects to the cluster named by
``RAY_ADDRESS`` or starts a local instance. Each task runs the runner's episode function, so rows are
identical to a local run with the same seed. A task whose worker dies (Ray's ``WorkerCrashedError``
and kin) becomes ``on_failure(task, "crashed", message)``, as in the local pool. It takes the task
function as an argument so that it needs nothing from the runner (no import cycle).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import Any


def run_on_ray(fn: Callable[[Any, Callable[[Any], None]], Any], tasks: list[Any], workers: int, *,
               on_failure: Callable[[Any, str, str], Any]) -> Iterator[Any]:
    try:
        import ray
    except ImportError as e:
        raise RuntimeError("the Ray executor needs Ray: pip install 'h2g-bench[ray]'") from e

    if not ray.is_initialized():
        # Ray's workers do not inherit this process's environment: hand them the reference-SIMD pin
        # (numeric_platform.pin_reference_simd), or their rows are another platform's bits
        from h2g_bench.numeric_platform import NATIVE_SIMD_OPT_OUT, REFERENCE_SIMD_ENV

        pinned = {k: os.environ[k] for k in (*REFERENCE_SIMD_ENV, NATIVE_SIMD_OPT_OUT) if k in os.environ}
        ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", **pinned}})
    remote = ray.remote(num_cpus=1, max_retries=0)(_call)
    pending = {remote.remote(fn, t): t for t in tasks}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            task = pending.pop(ref)
            try:
                yield ray.get(ref)
            except ray.exceptions.RayError as e:  # the worker died or the task could not be run
                yield on_failure(task, "crashed", f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")


def _call(fn: Callable[[Any, Callable[[Any], None]], Any], task: Any) -> Any:
    return fn(task, lambda _info: None)
