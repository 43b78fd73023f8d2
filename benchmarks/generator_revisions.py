"""How often the generator realises each motion kind, with and without flip-aware grasp choice.

Prints a table; not a test. Usage: python benchmarks/flip_mix.py [--objects 10] [--workers 2]

Builds the same N training-object units of the ``full`` plan (objects that ``mini`` does not use)
twice into temporary folders — the shipped generator (revision 2) and ``flip_aware_grasps=True`` —
and reports the realised motion mix against the configured one, the rotation of flips, the yield
and the time per kept episode.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time

import numpy as np

import h2g_bench  # noqa: F401
from h2g_bench.data.generator import GeneratorConfig
from h2g_bench.data.suites import SUITES, plan_units, run_units


def build(units, cfg: GeneratorConfig, workers: int) -> tuple[list[dict], float]:
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        recs = run_units(units, d, cfg, workers)
        return recs, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--first", type=int, default=100, help="index of the first training object of `full`")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    names = {f"train-{i:04d}" for i in range(a.first, a.first + a.objects)}
    units = [u for u in plan_units(SUITES["full"]) if u.object_id in names]
    base = GeneratorConfig()
    print(f"{len(units)} objects, {sum(len(u.slots) for u in units)} slots; configured mix {base.motion_mix}")
    print(f"{'generator':24s} {'episodes':>8s} {'flip':>6s} {'in_plane':>8s} {'transfer':>8s} "
          f"{'flip rot. median':>16s} {'oracle fails':>12s} {'s / episode':>11s}")
    for label, cfg in (("revision 2 (shipped)", base),
                       ("flip-aware grasps", dataclasses.replace(base, flip_aware_grasps=True))):
        recs, sec = build(units, cfg, a.workers)
        rows = [r for rec in recs for r in rec["rows"]]
        n = max(len(rows), 1)
        share = {k: 100 * sum(r["motion"] == k for r in rows) / n for k in ("flip", "in_plane", "transfer")}
        flips = [float(r["rotation_deg"]) for r in rows if r["motion"] == "flip"]
        med = f"{np.median(flips):.0f}°" if flips else "–"
        fails = 100 * sum(r["flagged"] == "1" for r in rows) / n
        print(f"{label:24s} {len(rows):8d} {share['flip']:5.1f}% {share['in_plane']:7.1f}% {share['transfer']:7.1f}% "
              f"{med:>16s} {fails:11.1f}% {a.workers * sec / n:11.1f}")


if __name__ == "__main__":
    main()
