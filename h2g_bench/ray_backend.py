"""Optional Ray backend: the same per-episode work units as the local pool, on a Ray cluster.

``pip install h2g-bench[ray]``; ``h2g-bench run --executor ray`` connects to the cluster named by
``RAY_ADDRESS`` or starts a local instance. Each task runs :func:`h2g_bench.runner.run_episode`,
so rows are identical to a local run with the same seed.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any


def run_on_ray(args: list[tuple[Any, str]], workers: int) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError as e:
        raise RuntimeError("the Ray executor needs Ray: pip install 'h2g-bench[ray]'") from e
    from h2g_bench.runner import _run_episode_star

    if not ray.is_initialized():
        ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": {"OMP_NUM_THREADS": "1"}})
    task = ray.remote(num_cpus=1)(_run_episode_star)
    pending = [task.remote(a) for a in args]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            yield ray.get(ref)
