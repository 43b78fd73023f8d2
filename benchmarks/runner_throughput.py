"""Runner throughput: episodes/s with 1 and 2 workers, and where the time goes (issue 6).

Prints a table; not a test. Usage:
    python benchmarks/runner_throughput.py --method oracle --suite mini --split test --limit 24
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from h2g_bench.data.io import Dataset
from h2g_bench.runner import RunSpec, run
from h2g_bench.synth.suites import ensure_suite


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", default="oracle")
    ap.add_argument("--suite", default="mini")
    ap.add_argument("--split", default="test")
    ap.add_argument("--limit", type=int, default=24)
    ap.add_argument("--dataset", default=None, help="a dataset folder instead of the suite's cached one")
    args = ap.parse_args()
    root = args.dataset or ensure_suite(args.suite)
    eps = Dataset(root).episode_ids(args.split, include_flagged=False)[: args.limit]
    spec = RunSpec(method=args.method, suite=args.suite, split=args.split, dataset_root=str(root))
    print(f"{'workers':>7s} {'episodes':>8s} {'wall s':>7s} {'eps/s':>6s} {'speed-up':>8s} "
          f"{'plan %':>6s} {'sim %':>6s} {'score %':>7s} {'arm %':>6s} {'reset %':>7s}")
    base = None
    for w in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            _, rows = run(spec, episodes=eps, out=Path(d), workers=w, progress=False)
            wall = time.perf_counter() - t
        rate = len(rows) / wall
        base = base or rate
        keys = ("plan_s", "sim_s", "score_s", "arm_s", "reset_s", "total_s")
        tot = {k: float(np.sum([r.get(k) or 0.0 for r in rows])) for k in keys}
        share = {k: 100 * tot[k] / tot["total_s"] for k in keys[:-1]}
        print(f"{w:7d} {len(rows):8d} {wall:7.1f} {rate:6.2f} {rate / base:8.2f} {share['plan_s']:6.1f} "
              f"{share['sim_s']:6.1f} {share['score_s']:7.1f} {share['arm_s']:6.1f} {share['reset_s']:7.1f}")


if __name__ == "__main__":
    main()
