"""Where on the table the R1 Lite's arms can grasp: the measurement behind generator revision 4's
workspace (issue 19: "widen the workspace to what the arms actually reach on the table").

Prints tables; not a test. Usage: python benchmarks/arm_reach.py [--step 0.02] [--height 0.04]

For every point of a grid over the table top, a top-down grasp at ``--height`` above the table (a
typical grasp centre of the suite's 4–16 cm objects) and its pre-grasp 10 cm above it are solved
with the suite's own IK (Pinocchio, the executor's tolerances) for both arms and ``--yaws`` wrist
yaws. A point counts as reachable when some arm reaches both poses at ``--min-yaws`` of the yaws or
more, since a grasp is chosen among several orientations. The script prints the reach map and the
largest axis-aligned rectangle of reachable points, shrunk by ``--margin`` (an object's grasp point
lies up to a few cm from its origin), which is what a revision's ``workspace_x`` / ``workspace_y``
can use.
"""

from __future__ import annotations

import h2g_bench  # noqa: F401  (first: it pins the reference SIMD kernels before NumPy loads)

# isort: split
import argparse
import time

import numpy as np

from h2g_bench.geometry import make_pose, rot_z
from h2g_bench.sim.kinematics import arm_kinematics
from h2g_bench.sim.robot import ARMS
from h2g_bench.sim.scene_constants import TABLE_CENTER, TABLE_SIZE, TABLE_TOP_Z

TOP_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP approach axis (z) pointing down


def reach_count(x: float, y: float, height: float, yaws: np.ndarray, rng: np.random.Generator) -> int:
    """The most yaws at which one arm reaches the grasp and its pre-grasp at (x, y)."""
    best = 0
    for arm in ARMS:
        kin = arm_kinematics(arm)
        n = 0
        for yaw in yaws:
            T = make_pose(rot_z(yaw) @ TOP_DOWN, [x, y, TABLE_TOP_Z + height])
            pre = T @ make_pose(None, [0.0, 0.0, -0.10])
            r1 = kin.ik(pre, None, restarts=4, rng=rng, max_iters=80)
            r2 = kin.ik(T, r1.q, restarts=1, rng=rng, max_iters=80) if r1.success else r1
            n += int(r1.success and r2.success)
        best = max(best, n)
    return best


def largest_rectangle(ok: np.ndarray) -> tuple[int, int, int, int]:
    """(i0, i1, j0, j1) inclusive of the largest all-True axis-aligned rectangle (histogram method)."""
    h = np.zeros(ok.shape[1], dtype=int)
    best, out = 0, (0, -1, 0, -1)
    for i in range(ok.shape[0]):
        h = np.where(ok[i], h + 1, 0)
        stack: list[int] = []
        for j in range(len(h) + 1):
            cur = h[j] if j < len(h) else 0
            while stack and h[stack[-1]] >= cur:
                top = stack.pop()
                left = stack[-1] + 1 if stack else 0
                area = h[top] * (j - left)
                if area > best:
                    best, out = area, (i - h[top] + 1, i, left, j - 1)
            stack.append(j)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--step", type=float, default=0.02)
    ap.add_argument("--height", type=float, default=0.04)
    ap.add_argument("--yaws", type=int, default=4)
    ap.add_argument("--min-yaws", type=int, default=2)
    ap.add_argument("--margin", type=float, default=0.03)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    xs = np.arange(TABLE_CENTER[0] - TABLE_SIZE[0] / 2, TABLE_CENTER[0] + TABLE_SIZE[0] / 2 + 1e-9, args.step)
    ys = np.arange(-TABLE_SIZE[1] / 2, TABLE_SIZE[1] / 2 + 1e-9, args.step)
    yaws = np.linspace(0, np.pi, args.yaws, endpoint=False)
    t0 = time.perf_counter()
    counts = np.array([[reach_count(x, y, args.height, yaws, rng) for y in ys] for x in xs])
    ok = counts >= args.min_yaws
    print(f"# reach map ({time.perf_counter() - t0:.0f} s): rows x {xs[0]:.2f}…{xs[-1]:.2f} m, columns y "
          f"{ys[0]:.2f}…{ys[-1]:.2f} m, digit = yaws reached (of {args.yaws}); '.' none")
    for x, row in zip(xs, counts):
        print(f"x={x:.2f} " + "".join(str(c) if c else "." for c in row))
    i0, i1, j0, j1 = largest_rectangle(ok)
    m = args.margin
    print(f"\nlargest reachable rectangle: x [{xs[i0]:.2f}, {xs[i1]:.2f}] y [{ys[j0]:.2f}, {ys[j1]:.2f}] m")
    print(f"with a {m * 100:.0f} cm margin:     x [{xs[i0] + m:.2f}, {xs[i1] - m:.2f}] "
          f"y [{ys[j0] + m:.2f}, {ys[j1] - m:.2f}] m")
    print(f"reachable share of the table top: {ok.mean() * 100:.1f} %")


if __name__ == "__main__":
    main()
