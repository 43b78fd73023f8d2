"""Where the retained pairs' similarity comes from: the calibration figures of issue 4.

Prints a table; not a test. Usage: python benchmarks/pair_similarity.py [--suite mini] [--every 1]

For each episode it recomputes the trajectory similarity of the paired UMI execution against the
hand's contact centre (the pair filter's score) and of the same UMI path *without* the operator's
deviations (the object path carried by the UMI grasp): the second is the ceiling that the deviation
model cannot lift, set by how far the UMI's TCP sits from the hand's contact centre.
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse

import numpy as np

from h2g_bench.data.io import Dataset
from h2g_bench.geometry import invert_pose
from h2g_bench.metrics import trajectory_similarity
from h2g_bench.synth.suites import suite_root

PAPER = (0.957, 0.958)  # mean, median of the paper's retained pairs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", default="mini")
    ap.add_argument("--dataset", default=None, help="a dataset folder (default: the suite's cache)")
    ap.add_argument("--every", type=int, default=1, help="use every n-th episode")
    a = ap.parse_args()
    ds = Dataset(a.dataset or suite_root(a.suite))
    kept, ceiling, offset = [], [], []
    for eid in ds.episode_ids()[:: a.every]:
        ep = ds.load(eid)
        g0 = ep.attrs["grasp_index"]
        hc = ep.manipulation_contact_centre()
        O = ep.truth["object_poses"][ep.attrs["hand_grasp_index"] : ep.attrs["hand_release_index"] + 1]
        tcp = (O @ (invert_pose(ep.start_pose) @ ep.arrays["gripper_poses"][g0]))[:, :3, 3]
        kept.append(float(ep.attrs["pair_similarity"]))
        ceiling.append(trajectory_similarity(tcp, hc))
        offset.append(1000 * float(np.linalg.norm(tcp - hc, axis=1).mean()))
    print(f"{ds.name}: {len(kept)} episodes")
    print(f"{'':34s} {'mean':>7s} {'median':>7s}")
    print(f"{'paper (retained pairs)':34s} {PAPER[0]:7.4f} {PAPER[1]:7.4f}")
    for label, v in (("ours (retained pairs)", kept), ("ours without UMI deviations", ceiling)):
        print(f"{label:34s} {np.mean(v):7.4f} {np.median(v):7.4f}")
    print(f"UMI TCP ↔ hand contact centre (mm): mean {np.mean(offset):.1f}, median {np.median(offset):.1f}, "
          f"90th percentile {np.percentile(offset, 90):.1f}")


if __name__ == "__main__":
    main()
