"""CosmoH2G costs and the sampler comparison (issue 7). Prints tables; not a test.

1. Training throughput, read from a checkpoint's provenance (samples/s per stage).
2. Inference seconds per episode (networks + post-optimisation) for DDPM-500 and the fast sampler,
   measured here on the first ``--limit`` test episodes.
3. With ``--runs``: the paired per-episode metric difference between two run files of the same
   split (e.g. ``cosmoh2g`` = DDPM-500 and ``cosmoh2g-ddim50``), with seeded bootstrap intervals.

    python benchmarks/cosmoh2g.py --limit 10
    python benchmarks/cosmoh2g.py --runs leaderboard/runs/mini --a cosmoh2g --b cosmoh2g-ddim50
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import json
import time
from pathlib import Path

import numpy as np

from h2g_bench.data.io import Dataset
from h2g_bench.metrics import bootstrap_mean
from h2g_bench.synth.suites import ensure_suite


def training(ck: Path) -> None:
    prov = json.loads((ck / "provenance.json").read_text())
    print(f"training ({ck.name}; {prov['episodes']} episodes of {prov['suite']}, dataset {prov['dataset_hash'][:12]})")
    print(f"{'stage':>8s} {'steps':>6s} {'seconds':>8s} {'samples/s':>9s} {'final loss':>10s}")
    for name, st in prov["train"]["stages"].items():
        print(f"{name:>8s} {st['steps']:6d} {st['seconds']:8.1f} {st['samples_per_s']:9.1f} {st['final_loss']:10.4f}")


def inference(method_name: str, suite: str, limit: int, fast_steps: int) -> None:
    from h2g_bench.registry import make_method

    m = make_method(method_name)
    ds = Dataset(ensure_suite(suite))
    ids = ds.episode_ids("test", include_flagged=False)[:limit]
    print(f"\ninference on {len(ids)} {suite}/test episodes (seconds per episode, mean ± sd)")
    print(f"{'sampler':>10s} {'steps':>6s} {'networks':>9s} {'total':>9s}")
    for sampler, steps in (("ddpm", 500), ("ddim", fast_steps)):
        net, tot = [], []
        for eid in ids:
            demo = ds.demo(eid)
            t = time.perf_counter()
            p = m.plan(demo, rng=np.random.default_rng(0), sampler=sampler, steps=steps)
            tot.append(time.perf_counter() - t)
            net.append(p.info["plan_seconds_networks"])
        print(f"{sampler:>10s} {steps:6d} {np.mean(net):6.2f}±{np.std(net):.2f} {np.mean(tot):6.2f}±{np.std(tot):.2f}")


def paired(runs: Path, a: str, b: str, split: str) -> None:
    def load(name):
        rows = [json.loads(x) for x in (runs / f"{name}__{split}__seed0.jsonl").read_text().splitlines() if x.strip()]
        return {r["episode_id"]: r for r in rows}

    ra, rb = load(a), load(b)
    common = sorted(set(ra) & set(rb))
    print(f"\n{a} − {b} on {split} ({len(common)} paired episodes; 95% bootstrap intervals)")
    for key, label in (("goa_deg", "GOA °"), ("success", "SR pp"), ("ts", "TS"), ("topa_deg", "TOPA °")):
        va = np.array([float(ra[e][key]) if ra[e][key] is not None else np.nan for e in common])
        vb = np.array([float(rb[e][key]) if rb[e][key] is not None else np.nan for e in common])
        scale = 100.0 if key == "success" else 1.0
        est = bootstrap_mean(scale * (va - vb))
        print(f"{label:>8s} {est.value:+8.3f}  [{est.low:+.3f}, {est.high:+.3f}]  "
              f"({a} {scale * np.nanmean(va):.3f}, {b} {scale * np.nanmean(vb):.3f})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", default="cosmoh2g")
    ap.add_argument("--suite", default="mini")
    ap.add_argument("--limit", type=int, default=10)
    ap.add_argument("--fast-steps", type=int, default=50)
    ap.add_argument("--runs", type=Path)
    ap.add_argument("--a", default="cosmoh2g")
    ap.add_argument("--b", default="cosmoh2g-ddim50")
    ap.add_argument("--split", default="test")
    args = ap.parse_args()
    from h2g_bench.registry import get_method_class

    training(get_method_class(args.method).shipped_checkpoint())
    if args.limit:
        inference(args.method, args.suite, args.limit, args.fast_steps)
    if args.runs:
        paired(args.runs, args.a, args.b, args.split)


if __name__ == "__main__":
    main()
