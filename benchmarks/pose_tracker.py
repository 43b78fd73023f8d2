"""How wrong the Demo's object poses are: the simulated pose tracker against FoundationPose's figures.

Prints a table; not a test. Usage:
    python benchmarks/pose_tracker.py [--suite smoke] [--revision 4] [--dataset DIR]

Per split and for the start and end reports: translation and rotation error of the Demo's
``object_pose_*`` against ``truth/object_pose_*``, the ADD (mean distance of the object's points
between the two poses) and the AUC of ADD over 0–10 cm, the figure FoundationPose publishes
(arXiv 2312.08344: tracking ADD 96.0 on YCB-Video, Table 5; 93.1 on YCBInEOAT, Table 4).
Episodes of revisions ≤ 3 carry exact poses (no truth/object_pose_*): they are reported as such.
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse

import numpy as np

from h2g_bench.data.io import Dataset
from h2g_bench.geometry import geodesic_angle, transform_points
from h2g_bench.synth.suites import GENERATOR_REVISION, suite_root

PUBLISHED = {"YCB-Video (Table 5)": 96.0, "YCBInEOAT (Table 4)": 93.1}  # FoundationPose tracking, ADD AUC


def add_auc(add_m: np.ndarray, max_m: float = 0.10) -> float:
    """Area under the accuracy–threshold curve of ADD over [0, max_m], in % (the BOP/YCB convention)."""
    thresholds = np.linspace(0.0, max_m, 1001)
    acc = (np.asarray(add_m)[None, :] <= thresholds[:, None]).mean(axis=1)
    return float(100 * np.trapezoid(acc, thresholds) / max_m)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="smoke")
    ap.add_argument("--revision", type=int, default=GENERATOR_REVISION)
    ap.add_argument("--dataset", default=None, help="a dataset folder (default: the suite's cache)")
    a = ap.parse_args()
    ds = Dataset(a.dataset or suite_root(a.suite, revision=a.revision))
    errs: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    exact = 0
    for eid in ds.episode_ids():
        ep = ds.load(eid)
        split = ds.rows[eid]["split"]
        if "object_pose_end" not in ep.truth:
            exact += 1
            continue
        for which in ("start", "end"):
            seen, true = ep.arrays[f"object_pose_{which}"], ep.truth[f"object_pose_{which}"]
            add = np.linalg.norm(transform_points(seen, ep.object_points) - transform_points(true, ep.object_points),
                                 axis=1).mean()
            errs.setdefault((split, which), []).append(
                (1000 * float(np.linalg.norm(seen[:3, 3] - true[:3, 3])),
                 float(np.degrees(geodesic_angle(seen[:3, :3], true[:3, :3]))), float(add)))
    print(f"{ds.name}: {len(ds.episode_ids())} episodes" + (f", {exact} with exact poses (revision ≤ 3)" if exact else ""))
    if not errs:
        return
    print(f"{'split':12s} {'pose':6s} {'n':>4s} {'trans mm (mean/p90)':>20s} {'rot ° (mean/p90)':>17s} "
          f"{'ADD mm':>7s} {'ADD AUC':>8s}")
    for (split, which), v in sorted(errs.items()):
        t, r, add = (np.asarray(x) for x in zip(*v))
        print(f"{split:12s} {which:6s} {len(t):4d} {t.mean():9.1f} / {np.percentile(t, 90):6.1f}   "
              f"{r.mean():7.2f} / {np.percentile(r, 90):5.2f}  {1000 * add.mean():7.1f} {add_auc(add):8.1f}")
    for label, auc in PUBLISHED.items():
        print(f"FoundationPose, {label}: ADD AUC {auc}")


if __name__ == "__main__":
    main()
