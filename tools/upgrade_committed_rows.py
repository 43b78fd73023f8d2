"""Bring the committed result rows to the current row format without recomputing anything.

Each row gets what :func:`h2g_bench.runner.upgrade_row` can set exactly: ``privileged`` (the method's
declaration), ``settings`` (the ``--set`` overrides its run was made with, from :data:`RUNS` of
``tools/rebuild_results.py``, the list the committed rows were produced from) and the key that includes
them, and a plan that never ran is no longer a success. It is what ``h2g-bench run --resume`` does to the
rows it keeps, for rows whose dataset is not on this machine. Run from the repository root; idempotent.

Usage: python tools/upgrade_committed_rows.py [--runs leaderboard/runs/mini]
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from h2g_bench.learning.fit import parse_overrides
from h2g_bench.registry import get_method_class, is_privileged
from h2g_bench.run_files import read_rows, rewrite_rows
from h2g_bench.runner import upgrade_row


def _runs_table() -> dict[str, tuple[str, dict]]:
    """run file name → (method, settings), from tools/rebuild_results.py."""
    spec = importlib.util.spec_from_file_location("rebuild", Path(__file__).with_name("rebuild_results.py"))
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    return {f"{label or method}__{split}__seed0.jsonl": (method, parse_overrides(sets))
            for method, split, label, sets in tool.RUNS}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="leaderboard/runs/mini")
    a = ap.parse_args()
    table = _runs_table()
    for path in sorted(Path(a.runs).glob("*.jsonl")):
        if path.name not in table:
            print(f"- {path}: not in tools/rebuild_results.py RUNS, left as it is")
            continue
        method, settings = table[path.name]
        rows = read_rows(path)
        new = [upgrade_row(r, privileged=is_privileged(get_method_class(method)), settings=settings) for r in rows]
        flipped = sum(bool(a.get("success")) != bool(b.get("success")) for a, b in zip(rows, new))
        if new != rows:
            rewrite_rows(path, new)
        print(f"{'upgraded' if new != rows else 'current '} {path.name}: {len(rows)} rows"
              + (f", {flipped} never-executed rows no longer counted as successes" if flipped else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
