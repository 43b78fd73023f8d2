"""Where the generator's takes die, per requested motion: why the kept motion mix drifts from ``motion_mix``.

Prints tables; not a test. Usage:
    python benchmarks/generation_funnel.py [--objects 8] [--split test|train] [--first 0] [--tasks 30]
        [--revision 3] [--kinds flip in_plane transfer] [--set key=value ...]

For each object of the chosen units of the ``full`` plan (default: the first 8 evaluation objects,
which every suite shares) it plans ``--tasks`` tasks of each motion kind with the generator's own
planner (start pose, grasp, hand placement, reachable motion; no demonstration, no validation) and
tallies how each ended. A second table follows every hand placement the planner attempted
(:func:`h2g_bench.synth.generator.place_demonstration_grasp`): how often the hand fit fails and why
(:func:`h2g_bench.synth.grasp_synthesis.fit_hand`), how often the imitation bound rejects, and how
far the hand's contact centre lies from the UMI's jaw centre, along the jaws' closing axis (x) and
across it (y–z), against ``max_centre_offset``. ``--set`` changes fields of the revision's preset
(values parsed as JSON where they can be), e.g. ``--set max_centre_offset=0.012``.
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import collections
import dataclasses
import time

import numpy as np

from h2g_bench.learning.fit import parse_overrides
from h2g_bench.synth import generator as gen
from h2g_bench.synth.hand import HandModel
from h2g_bench.synth.objects import make_object
from h2g_bench.synth.suites import REVISIONS, SUITES, generator_config, object_id, plan_units


class _Recorder:
    """Wraps the planner's placement step to keep every attempt's outcome."""

    def __init__(self) -> None:
        self.placements: list[gen.Placement] = []
        self._inner = gen.place_demonstration_grasp

    def __call__(self, *args, **kwargs) -> gen.Placement:
        p = self._inner(*args, **kwargs)
        self.placements.append(p)
        return p


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", type=int, default=8)
    ap.add_argument("--split", choices=("train", "test"), default="test")
    ap.add_argument("--first", type=int, default=0, help="index of the first object of the split")
    ap.add_argument("--tasks", type=int, default=30, help="tasks planned per object and motion kind")
    ap.add_argument("--revision", type=int, default=max(REVISIONS))
    ap.add_argument("--kinds", nargs="*", default=["flip", "in_plane", "transfer"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    a = ap.parse_args()
    cfg = dataclasses.replace(generator_config(a.revision), **parse_overrides(a.set))
    names = {object_id(a.split, i) for i in range(a.first, a.first + a.objects)}
    units = [u for u in plan_units(SUITES["full"]) if u.object_id in names]
    assets = []
    for u in units:  # the object a unit builds first (a unit replaces it only if too few cases fill)
        family, mesh = make_object(u.category, np.random.default_rng(gen.derive_seed(u.seed, "mesh", 0)))
        assets.append((u, gen.ObjectAsset.build(u.object_id, u.category, family, mesh,
                                                gen.derive_seed(u.seed, "asset", 0), cfg.object_points)))
    print(f"revision {a.revision}{' with ' + ', '.join(a.set) if a.set else ''}; {len(units)} {a.split} objects, "
          f"{a.tasks} tasks each per motion; max_centre_offset {1000 * cfg.max_centre_offset:.0f} mm")
    rec = _Recorder()
    gen.place_demonstration_grasp = rec
    try:
        for kind in a.kinds:
            outcomes: collections.Counter[str] = collections.Counter()
            planned_by_object: dict[str, int] = {}
            rec.placements.clear()
            t0 = time.perf_counter()
            for u, asset in assets:
                demo = u.slots[0].demonstrator
                hand = HandModel(demo.hand_length, demo.side, cfg.hand_points, seed=gen.derive_seed(u.seed, "hand"))
                mass = float(asset.mesh.volume * 1000.0)
                for t in range(a.tasks):
                    rng = np.random.default_rng(gen.derive_seed(u.seed, "funnel", kind, t))
                    try:
                        task = gen._plan_task(asset, hand, kind, mass, rng, cfg)
                        outcomes[f"planned: {task.kind}"] += 1
                        if task.kind == kind:
                            planned_by_object[u.object_id] = planned_by_object.get(u.object_id, 0) + 1
                    except gen.Rejected as e:
                        outcomes[str(e)] += 1
            n = sum(outcomes.values())
            print(f"\nrequested {kind}: {n} tasks, {time.perf_counter() - t0:.0f} s")
            for reason, c in outcomes.most_common():
                print(f"  {100 * c / n:5.1f} %  {c:5d}  {reason}")
            print(f"  planned as {kind}, by object (of {a.tasks}): "
                  + ", ".join(f"{u.object_id} {planned_by_object.get(u.object_id, 0)}" for u, _ in assets))
            _placement_table(rec.placements)
    finally:
        gen.place_demonstration_grasp = rec._inner


def _placement_table(placements: list[gen.Placement]) -> None:
    n = len(placements)
    if not n:
        return
    fails = collections.Counter(p.failure or "paired" for p in placements)
    print(f"  hand placements tried: {n}")
    for reason, c in fails.most_common():
        print(f"    {100 * c / n:5.1f} %  {reason}")
    off = np.array([p.offset for p in placements if p.offset is not None]) * 1000
    if len(off):
        x, yz, tot = np.abs(off[:, 0]), np.linalg.norm(off[:, 1:], axis=1), np.linalg.norm(off, axis=1)
        q = (25, 50, 75)
        print("  contact centre − UMI centre (mm), quartiles: "
              f"along the jaws {np.percentile(x, q).round(1)}, across {np.percentile(yz, q).round(1)} "
              f"(of which along the approach, signed: {np.percentile(off[:, 2], q).round(1)}), "
              f"total {np.percentile(tot, q).round(1)}")
        by_type: dict[str, list[float]] = {}
        for p in placements:
            if p.offset is not None:
                by_type.setdefault(p.hand_grasp.grasp_type, []).append(1000 * float(np.linalg.norm(p.offset)))
        print("  median total offset by grasp type (mm): "
              + ", ".join(f"{k} {np.median(v):.1f} (n={len(v)})" for k, v in sorted(by_type.items())))


if __name__ == "__main__":
    main()
