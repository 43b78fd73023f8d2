"""Hand cues the optimisation baselines read from the observed 21 keypoints (MANO order)."""

from __future__ import annotations

import numpy as np

from h2g_bench.geometry import normalize

PALM_IDX = (0, 1, 10)  # wrist, index MCP, ring MCP: the palm plane
THUMB_TIP, INDEX_TIP = 16, 17


def palm_normal(kp: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """Unit normal of the palm plane, oriented toward the point ``toward`` (the grasped object)."""
    a, b, c = kp[list(PALM_IDX)]
    n = normalize(np.cross(b - a, c - a))
    return n if np.dot(toward - a, n) >= 0 else -n


def pinch_point(kp: np.ndarray) -> np.ndarray:
    """Midpoint of the thumb and index fingertips: where the hand holds the object."""
    return 0.5 * (kp[THUMB_TIP] + kp[INDEX_TIP])


__all__ = ["INDEX_TIP", "PALM_IDX", "THUMB_TIP", "palm_normal", "pinch_point"]
