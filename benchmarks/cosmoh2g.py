"""CosmoH2G costs and the sampler comparison (issue 7). Prints tables; not a test.

1. Training throughput, read from a checkpoint's provenance (samples/s per stage).
2. Inference seconds per episode (networks + post-optimisation) for DDPM-500 and the fast sampler,
   measured here on the first ``--limit`` test episodes.
3. With ``--runs``: the paired per-episode metric difference between two runs of the same split
   (e.g. ``cosmoh2g`` = DDPM-500 and ``cosmoh2g-ddim10``), at every evaluation seed both have and
   averaged over those seeds, with seeded bootstrap intervals and McNemar's test.

    python benchmarks/cosmoh2g.py --limit 10
    python benchmarks/cosmoh2g.py --limit 0 --runs leaderboard/runs --a cosmoh2g-ddim10 --b cosmoh2g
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


def paired(runs: Path, a: str, b: str, split: str, suite: str) -> None:
    """A − B on the same episodes, at each evaluation seed both have, and averaged over those seeds.

    Re-seeding moves a stochastic method's SR by several points (``h2g-bench leaderboard`` writes the
    spread to seeds.csv), so one seed's paired difference carries that noise; averaging each episode
    over seeds first removes part of it, and its interval is the one to read."""
    from h2g_bench.comparisons import METRICS, Arm, paired_bootstrap_diff, select_arm, stable_seed
    from h2g_bench.comparisons import _sr_test as sr_test
    from h2g_bench.comparisons import _values as metric_values
    from h2g_bench.leaderboard import load_rows
    from h2g_bench.seed_spread import common_episodes, seed_arms, seed_averaged, seed_spread

    df = load_rows(runs)
    seeds_a, _ = seed_arms(df, a, suite, split)
    seeds_b, _ = seed_arms(df, b, suite, split)
    seeds = [s for s in seeds_a if s in seeds_b]
    print(f"\n{a} − {b} on {suite}/{split}, paired over episodes (95% bootstrap intervals; b / c: episodes only "
          f"{a} / only {b} solved, exact McNemar p)")
    print(f"{'seed':>10s} {'n':>4s} {'SR a':>6s} {'SR b':>6s} {'ΔSR (points)':>24s} {'b / c':>8s} {'p':>6s} "
          f"{'ΔTOPA (°)':>24s} {'ΔGOA (°)':>24s}")
    sr, topa, goa = (next(m for m in METRICS if m.key == k) for k in ("SR", "TOPA", "GOA"))

    def interval(xa, xb, key, *tag) -> str:
        keep = np.isfinite(xa) & np.isfinite(xb)
        e = paired_bootstrap_diff(xa[keep], xb[keep], seed=stable_seed("cosmoh2g benchmark", a, b, key, *tag))
        return f"{e.value:+7.2f} [{e.low:+7.2f}, {e.high:+7.2f}]"

    for seed in seeds:
        ra, rb = common_episodes([select_arm(df, Arm(name), suite, split, seed)[0] for name in (a, b)])
        sa, sb = metric_values(ra, sr), metric_values(rb, sr)
        bb, cc, p, _ = sr_test(sa, sb, True)
        d_sr, d_topa, d_goa = (interval(metric_values(ra, m), metric_values(rb, m), m.key, seed) for m in (sr, topa, goa))
        print(f"{seed:>10d} {len(ra):4d} {sa.mean():6.2f} {sb.mean():6.2f} "
              f"{d_sr:>24s} {int(bb):3d} / {int(cc):<3d} {p:6.3f} {d_topa:>24s} {d_goa:>24s}")
    if len(seeds) > 1:
        ma, mb = seed_averaged(df, a, suite, split, seeds), seed_averaged(df, b, suite, split, seeds)
        m = ma.merge(mb, on=["episode_id", "episode_sha256"], suffixes=("_a", "_b"))
        print(f"{'mean of ' + str(len(seeds)):>10s} {len(m):4d} {m['SR_a'].mean():6.2f} {m['SR_b'].mean():6.2f} "
              f"{interval(m['SR_a'].to_numpy(), m['SR_b'].to_numpy(), 'SR', 'mean'):>24s} {'':>9s} {'':>6s} "
              f"{interval(m['TOPA_a'].to_numpy(), m['TOPA_b'].to_numpy(), 'TOPA', 'mean'):>24s}")
    spread = seed_spread(df[df["method"].isin([a, b]) & (df["suite"] == suite) & (df["split"] == split)])
    for name in (a, b):
        mine = spread[spread["method"] == name]
        if len(mine):
            print(f"  {name}: SR over seeds {', '.join(map(str, mine['seed']))}: {mine['SR_seeds_mean'].iloc[0]:.2f} "
                  f"± {mine['SR_seeds_sd'].iloc[0]:.2f} (sd), range {mine['SR_pct'].min():.2f}–{mine['SR_pct'].max():.2f}")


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
        paired(args.runs, args.a, args.b, args.split, args.suite)


if __name__ == "__main__":
    main()
