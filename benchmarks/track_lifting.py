"""What depth buys the track-based baselines: object poses lifted from the Demo's tracks, with and
without the RGB-D readings, against the true object trajectory.

Prints a table; not a test. Usage:
    python benchmarks/track_lifting.py [--suite smoke] [--revision 4] [--split test] [--every 1]

The lift is the one MimicFunc and 3DFlowAction plan on (``methods.common.tracking.track_object_poses``,
all tracks) over each episode's manipulation window; errors are of the object's origin and rotation
against ``truth/object_poses``, over the window (mean) and at its last frame (where the placement is
read). Episodes without ``object_tracks_depth`` (revisions ≤ 3) are reported for the monocular lift only.
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import time

import numpy as np

from h2g_bench.data.io import Dataset
from h2g_bench.geometry import geodesic_angle
from h2g_bench.manipulation import manipulation_window
from h2g_bench.methods.common.tracking import track_object_poses
from h2g_bench.synth.suites import GENERATOR_REVISION, suite_root


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="smoke")
    ap.add_argument("--revision", type=int, default=GENERATOR_REVISION)
    ap.add_argument("--dataset", default=None, help="a dataset folder (default: the suite's cache)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--every", type=int, default=1, help="use every n-th episode")
    a = ap.parse_args()
    ds = Dataset(a.dataset or suite_root(a.suite, revision=a.revision))
    res: dict[str, list[tuple[float, float, float, float]]] = {}
    for eid in ds.episode_ids(a.split)[:: a.every]:
        ep = ds.load(eid)
        demo = ep.to_demo()
        frames = np.arange(*np.add(manipulation_window(demo), (0, 1)))
        true = ep.truth["object_poses"][frames]
        modes = [("monocular", False)] + ([("with depth", True)] if "object_tracks_depth" in ep.arrays else [])
        for label, use_depth in modes:
            t0 = time.process_time()
            O = track_object_poses(demo, frames, use_depth=use_depth)
            cpu = time.process_time() - t0
            e_t = 1000 * np.linalg.norm(O[:, :3, 3] - true[:, :3, 3], axis=1)
            e_r = np.degrees(geodesic_angle(O[:, :3, :3], true[:, :3, :3]))
            res.setdefault(label, []).append((float(e_t.mean()), float(e_t[-1]), float(e_r[-1]), cpu))
    print(f"{ds.name} {a.split}: {len(ds.episode_ids(a.split)[:: a.every])} episodes")
    print(f"{'lift':12s} {'n':>4s} {'mean err mm (med)':>18s} {'end err mm (med)':>17s} {'end err ° (med)':>16s} "
          f"{'CPU s/ep':>9s}")
    for label, v in res.items():
        m, e, r, c = (np.asarray(x) for x in zip(*v))
        print(f"{label:12s} {len(m):4d} {m.mean():9.1f} ({np.median(m):5.1f}) {e.mean():9.1f} ({np.median(e):5.1f}) "
              f"{r.mean():8.1f} ({np.median(r):5.1f}) {c.mean():9.2f}")


if __name__ == "__main__":
    main()
