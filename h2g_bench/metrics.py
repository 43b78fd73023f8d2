"""The paper's evaluation metrics (appendix "Evaluation Metrics") and their aggregation.

- GOA: angle between the planned (or executed) and ground-truth grasp orientation, 180°-symmetric.
- SR: success when the final object position is within 0.1·W of the target.
- TS: FastDTW distance between two 3-D position trajectories divided by the warping-path length,
  S = 1 − min(D/τ, 1) with τ = 0.2·W.
- TOPA: geodesic angle between the final and target object orientation (deg), averaged over all
  trials, failures included.

W is the table width (0.70 m for the R1 Lite scene); it is a parameter, recorded in every row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fastdtw import fastdtw

from h2g_bench.geometry import geodesic_angle, grasp_angle

TABLE_WIDTH = 0.70
SR_FRACTION = 0.1
TS_FRACTION = 0.2


def goa_deg(R_plan: np.ndarray, R_true: np.ndarray) -> float:
    """Grasp orientation accuracy (deg), symmetric under a 180° turn about the approach axis."""
    return float(np.degrees(grasp_angle(np.asarray(R_plan)[:3, :3], np.asarray(R_true)[:3, :3])))


def success(final_pos: np.ndarray, target_pos: np.ndarray, table_width: float = TABLE_WIDTH) -> bool:
    return success_at(float(np.linalg.norm(np.asarray(final_pos) - np.asarray(target_pos))), table_width)


def success_at(distance_m: float, table_width: float = TABLE_WIDTH) -> bool:
    """SR's test on a distance already computed (the env's per-step evaluation has it)."""
    return bool(distance_m <= SR_FRACTION * table_width)


def dtw_distance(a: np.ndarray, b: np.ndarray, radius: int = 1) -> float:
    """FastDTW distance divided by the length of the warping path (metres)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or len(a) == 0 or len(b) == 0:
        raise ValueError(f"dtw_distance needs two non-empty (N, D) trajectories, got {a.shape} and {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("dtw_distance got a non-finite trajectory")
    dist, path = fastdtw(a, b, radius=radius, dist=2)
    return float(dist) / len(path)


def trajectory_similarity(a: np.ndarray, b: np.ndarray, table_width: float = TABLE_WIDTH) -> float:
    tau = TS_FRACTION * table_width
    return 1.0 - min(dtw_distance(a, b) / tau, 1.0)


def topa_deg(R_final: np.ndarray, R_target: np.ndarray) -> float:
    return float(np.degrees(geodesic_angle(np.asarray(R_final)[:3, :3], np.asarray(R_target)[:3, :3])))


def resample_polyline(p: np.ndarray, n: int) -> np.ndarray:
    """Resample a trajectory to ``n`` points uniformly in time index (keeps DTW cost bounded)."""
    p = np.asarray(p, dtype=float)
    if len(p) == n:
        return p
    s = np.linspace(0, len(p) - 1, n)
    i0 = np.floor(s).astype(int)
    i1 = np.minimum(i0 + 1, len(p) - 1)
    f = (s - i0)[:, None]
    return (1 - f) * p[i0] + f * p[i1]


# ----------------------------------------------------------------------------- aggregation
@dataclass(frozen=True)
class Estimate:
    """A point estimate with a 95% interval and the sample size it came from."""

    value: float
    low: float
    high: float
    n: int


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> Estimate:
    """Wilson score interval for a binomial rate; well-behaved at 0 % and 100 %."""
    if n == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return Estimate(p, max(0.0, centre - half), min(1.0, centre + half), n)


def bootstrap_mean(values: np.ndarray, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> Estimate:
    """Percentile bootstrap interval of the mean; seeded so tables regenerate byte for byte."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return Estimate(float("nan"), float("nan"), float("nan"), 0)
    if len(x) == 1:
        return Estimate(float(x[0]), float(x[0]), float(x[0]), 1)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    means = x[idx].mean(axis=1)
    a = (1 - level) / 2
    return Estimate(float(x.mean()), float(np.quantile(means, a)), float(np.quantile(means, 1 - a)), len(x))
