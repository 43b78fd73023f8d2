"""Each committed run of the rebuild re-timed alone on its first cases (issue 21 item 5): what the
evaluation half of a rebuild costs on a quiet machine, against what the committed rows recorded.

Prints a Markdown table; not a test. Usage:
    python benchmarks/run_cost.py [--limit 8] [--workers 2] [--only LABEL ...]

The committed rows' ``total_s`` is what each episode took when it was run, and the revision-5 rebuild
ran its evaluations beside two trainings, so those seconds mix the work with the contention. Here
every run of ``tools/rebuild_results.py`` (the same method, split, label, inference overrides and
checkpoint) runs its first ``--limit`` cases on one worker into a temporary folder, one run at a time;
its episodes' seconds over the committed rows' seconds for the same cases scale the run's committed
total to a predicted one alone. The evaluation's wall time on ``--workers`` workers is that sum over
the workers (the runner's 2 workers measured 1.99× one, docs/results.md).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "leaderboard" / "runs" / "mini"


def rebuild_tool():
    spec = importlib.util.spec_from_file_location("rebuild_results", ROOT / "tools" / "rebuild_results.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def rows(path: Path) -> dict[str, dict]:
    return {r["episode_id"]: r for r in map(json.loads, path.read_text().splitlines()) if "episode_id" in r}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--revision", type=int, default=5)
    ap.add_argument("--only", nargs="*", default=None, help="run labels (default: all)")
    a = ap.parse_args()
    tool = rebuild_tool()
    cli = [sys.executable, "-m", "h2g_bench.cli"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    print("| run | committed s (all cases) | first cases: committed s | alone s | predicted s alone |")
    print("|---|---:|---:|---:|---:|")
    committed_all = predicted_all = 0.0
    for _label, cmd, _ck in tool.run_commands(a.revision, cli, 1, None):
        name = cmd[cmd.index("--label") + 1] if "--label" in cmd else cmd[cmd.index("--method") + 1]
        split = cmd[cmd.index("--split") + 1]
        if a.only is not None and name not in a.only:
            continue
        seed = cmd[cmd.index("--seed") + 1] if "--seed" in cmd else "0"
        committed = rows(COMMITTED / f"{name}__{split}__seed{seed}.jsonl")
        with tempfile.TemporaryDirectory() as d:
            c = list(cmd)
            c[c.index("--out") + 1] = d
            c.remove("--resume")
            c += ["--limit", str(a.limit)]
            subprocess.run(c, cwd=ROOT, env=env, check=True, capture_output=True, text=True)
            (f,) = Path(d).rglob("*.jsonl")
            now = rows(f)
        then = sum(float(committed[e]["total_s"]) for e in now)
        alone = sum(float(r["total_s"]) for r in now.values())
        total = sum(float(r["total_s"]) for r in committed.values())
        pred = total * alone / then
        committed_all += total
        predicted_all += pred
        print(f"| {name} {split} | {total:.0f} | {then:.1f} | {alone:.1f} | {pred:.0f} |", flush=True)
    print(f"\ncommitted rows: {committed_all:.0f} s of episodes; predicted alone {predicted_all:.0f} s, "
          f"about {predicted_all / a.workers / 60:.0f} min on {a.workers} workers")


if __name__ == "__main__":
    main()
