"""The learned methods side by side (issues 7 and 8): parameters, training cost, inference cost and
the four metrics on the default suite's test split. Prints a Markdown table; not a test.

Everything is read from what is committed — each shipped checkpoint's provenance (training time,
samples/s, the machine's measurement when it was trained) and the committed run rows (plan
seconds per episode, as measured during the run) — so the table describes exactly the numbers in
``leaderboard/``; nothing is re-timed here.

    python benchmarks/learned_methods.py [--runs leaderboard/runs/mini] [--leaderboard leaderboard/leaderboard.csv]
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from h2g_bench.registry import available_methods, get_method_class


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", default="leaderboard/runs/mini")
    ap.add_argument("--leaderboard", default="leaderboard/leaderboard.csv")
    ap.add_argument("--split", default="test")
    a = ap.parse_args()
    lb = pd.read_csv(a.leaderboard)
    lb = lb[(lb.split == a.split) & (lb.group == "all")].set_index("method")
    print("| method | parameters | train min | samples/s | plan s/episode | n | GOA° | SR % | TS | TOPA° |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in available_methods():
        cls = get_method_class(name)
        if not getattr(cls, "learned", False):
            continue
        ck = cls.shipped_checkpoint()
        if not (ck / "model.pt").exists():
            print(f"| {name} | — | not trained | | | | | | | |")
            continue
        m = cls.from_defaults()
        params = sum(p.numel() for net in m.nets().values() for p in net.parameters())
        stages = json.loads((ck / "provenance.json").read_text())["train"]["stages"]
        trained = [s for s in stages.values() if "from" not in s]  # a reused Stage I cost nothing here
        minutes = sum(s["seconds"] for s in trained) / 60
        rate = " / ".join(f"{s['samples_per_s']:.0f}" for s in trained)
        rows_file = Path(a.runs) / f"{name}__{a.split}__seed0.jsonl"
        plan = "—"
        if rows_file.exists():
            rows = [json.loads(x) for x in rows_file.read_text().splitlines() if x.strip()]
            plan = f"{np.mean([r['plan_s'] for r in rows if r.get('plan_s') is not None]):.2f}"
        if name in lb.index:
            r = lb.loc[name]
            metrics = f"{int(r.n)} | {r.GOA_deg:.1f} | {r.SR_pct:.1f} | {r.TS:.3f} | {r.TOPA_deg:.1f}"
        else:
            metrics = "— | not run | | |"
        print(f"| {name} | {params / 1e6:.2f} M | {minutes:.1f} | {rate} | {plan} | {metrics} |")


if __name__ == "__main__":
    main()
