"""What each generator revision produces on the same objects: motion mix, pair similarity, yield, cost.

Prints a table; not a test. Usage:
    python benchmarks/generator_revisions.py [--objects 10] [--split train|test] [--first N] [--workers 2]
        [--revisions 2 3] [--suite full|mini] [--interleave]
        [--variant 'label:key=value,key=value' ...] [--per-object]

Issue 19's throughput (kept episodes per CPU second against revision 3) is best read with
``--interleave``: every object is built by each generator in turn, so the machine's drift within a
sitting (identical builds have differed by ±30 %) lands on all of them; two processes with disjoint
``--first`` use two cores.

Builds the same N training-object units of the ``full`` plan (objects that ``mini`` does not use; or,
with ``--split test --first 0``, evaluation objects, which both suites share) into
a temporary folder per revision (and per ``--variant``: a revision's preset with some fields changed,
for calibration experiments) and reports the realised motion mix against the configured one, the
rotation of flips, the retained pairs' similarity (the paper: mean 0.957, median 0.958), the share
flagged by the oracle replay, episodes kept per slot, and CPU seconds per kept episode.
``--per-object`` adds a line per object under each generator (kept of planned, CPU seconds, similarity,
the commonest rejections): a suite-wide figure can hide one object whose cases collapse under a preset,
as test-001's did with a 6.5 mm centre bound on revision 5, then a draft (docs/data.md).
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import dataclasses
import tempfile
import time

import numpy as np

from h2g_bench.synth.generator import GeneratorConfig
from h2g_bench.synth.suites import REVISIONS, SUITES, generator_config, object_id, plan_units, run_units


def build(units, cfg: GeneratorConfig, workers: int) -> tuple[list[dict], float]:
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        recs = run_units(units, d, cfg, workers)
        return recs, time.perf_counter() - t


def parse_variant(text: str) -> tuple[str, int, dict]:
    """'label@rev:key=value,…' → (label, revision, overrides); values parsed as Python literals."""
    import ast

    head, _, body = text.partition(":")
    label, _, rev = head.partition("@")
    over = {}
    for kv in filter(None, body.split(",")):
        k, _, v = kv.partition("=")
        over[k.strip()] = ast.literal_eval(v.strip())
    return label, int(rev or max(REVISIONS)), over


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objects", type=int, default=10)
    ap.add_argument("--first", type=int, default=None,
                    help="index of the first object of the split (default: 100 of `full`, 0 of `mini`)")
    ap.add_argument("--suite", choices=("full", "mini"), default="full",
                    help="full: its objects of --split; mini: its training and validation objects (the ones "
                         "`data generate --suite mini` builds where a pack holds the evaluation splits)")
    ap.add_argument("--split", choices=("train", "test"), default="train",
                    help="train: training objects of `full` (no oracle filter); test: the evaluation objects "
                         "(every case must pass the oracle, with the extra takes: the cost of `make run`)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--revisions", type=int, nargs="*", default=sorted(REVISIONS),
                    help="listed revisions, or draft ones (suites.DRAFT_REVISIONS)")
    ap.add_argument("--variant", action="append", default=[], help="label@revision:key=value,key=value")
    ap.add_argument("--per-object", action="store_true", help="also print each object's kept cases, CPU "
                    "seconds, similarity and commonest rejections")
    ap.add_argument("--interleave", action="store_true", help="build object by object, each with every "
                    "generator in turn, in this process (--workers ignored): these machines' speed drifts by "
                    "±30 %% within a sitting, and interleaving lands the drift on every generator alike "
                    "(run two with disjoint --first for two cores)")
    a = ap.parse_args()
    if a.suite == "mini":
        first = a.first or 0
        units = [u for u in plan_units(SUITES["mini"]) if not u.slots[0].validate][first : first + a.objects]
    else:
        first = 100 if a.first is None else a.first
        names = {object_id(a.split, i) for i in range(first, first + a.objects)}
        units = [u for u in plan_units(SUITES["full"]) if u.object_id in names]
    n_slots = sum(len(u.slots) for u in units)
    runs = [(f"revision {r}", generator_config(r)) for r in a.revisions]
    for v in a.variant:
        label, rev, over = parse_variant(v)
        runs.append((label, dataclasses.replace(generator_config(rev), **over)))
    print(f"{len(units)} objects, {n_slots} slots; configured mix {GeneratorConfig().motion_mix}")
    built = interleaved(units, runs) if a.interleave else None
    print(f"{'generator':22s} {'kept':>5s} {'flip':>6s} {'in_plane':>8s} {'transfer':>8s} {'flip rot.':>9s} "
          f"{'sim mean':>8s} {'median':>7s} {'flagged':>7s} {'s / ep':>6s} {'kept/CPU s':>10s} {'replaced':>8s}")
    print(f"{'paper':22s} {'':>5s} {'':>6s} {'':>8s} {'':>8s} {'':>9s} {0.957:8.3f} {0.958:7.3f}")
    for label, cfg in runs:
        recs = built[label] if built is not None else build(units, cfg, a.workers)[0]
        rows = [r for rec in recs for r in rec["rows"]]
        n = max(len(rows), 1)
        share = {k: 100 * sum(r["motion"] == k for r in rows) / n for k in ("flip", "in_plane", "transfer")}
        flips = [float(r["rotation_deg"]) for r in rows if r["motion"] == "flip"]
        med = f"{np.median(flips):.0f}°" if flips else "–"
        sim = np.array([float(r["pair_similarity"]) for r in rows]) if rows else np.array([np.nan])
        fails = 100 * sum(r["flagged"] == "1" for r in rows) / n
        cpu = sum(rec["seconds"] for rec in recs)
        replaced = sum(rec["rejected"].get("object replaced", 0) for rec in recs)
        print(f"{label:22s} {len(rows):5d} {share['flip']:5.1f}% {share['in_plane']:7.1f}% {share['transfer']:7.1f}% "
              f"{med:>9s} {sim.mean():8.4f} {np.median(sim):7.4f} {fails:6.1f}% {cpu / n:6.1f} "
              f"{len(rows) / max(cpu, 1e-9):10.4f} {replaced:8d}", flush=True)
        if a.per_object:
            for rec in sorted(recs, key=lambda r: r["object_id"]):
                print("  " + per_object_line(rec), flush=True)


def interleaved(units, runs: list[tuple[str, GeneratorConfig]]) -> dict[str, list[dict]]:
    """Each generator's unit records, built one object at a time with every generator in turn."""
    recs: dict[str, list[dict]] = {label: [] for label, _ in runs}
    with tempfile.TemporaryDirectory() as d:
        for u in units:
            for k, (label, cfg) in enumerate(runs):
                recs[label] += run_units([u], f"{d}/{k}", cfg, 1)
    return recs


def per_object_line(rec: dict) -> str:
    """One object's record (suites.run_units) as a line: kept of planned, CPU s, similarity, top rejections."""
    sims = [float(r["pair_similarity"]) for r in rec["rows"]]
    sim = f"{np.mean(sims):.4f}" if sims else "–"
    top = sorted(rec["rejected"].items(), key=lambda kv: (-kv[1], kv[0]))[:3]
    why = "; ".join(f"{k} ×{v}" for k, v in top) or "no rejection"
    return f"{rec['object_id']}: kept {len(rec['rows'])} of {rec['slots']}, {rec['seconds']:.0f} s, similarity {sim}, {why}"


if __name__ == "__main__":
    main()
