"""A compact stored form of the observed hand surface: int8 offsets from the joint each point moves with.

Why: the observed hand (778 points a frame) was two thirds of an episode file even as float16, which
kept the default suite's evaluation splits over the 80 MB a committed pack may take (issue 19). The
hand estimator's noise moves every surface point with its joint (``synth.observe.observe_hand``), so a
point's offset from that joint's *observed* keypoint is the hand's own rigid shape, a few centimetres
at most. Stored as int8 on a grid of ``k · 0.25 mm`` (k the smallest that holds the largest offset:
0.5–0.75 mm for adult hands, whose points lie up to ~9 cm from their joint) a point is off by at most
0.375 mm, about float16's own error at the hand's coordinates (0.24 mm at 0.5–1 m, 0.49 mm above 1 m),
in half the bytes.

In memory an episode always carries ``hand_points`` as float32 values already on the grid (the
generator quantises with :func:`quantize_hand_points`) together with ``hand_point_joint``; saving
encodes and loading decodes them, and the round trip is bit for bit (checked at save, so a file
never silently differs from the episode it was written from).
"""

from __future__ import annotations

import numpy as np

GRID_STEP_M = 0.00025  # the steps the offsets' quantisation step is a multiple of
_INT8_MAX = 127


def offset_step(offsets: np.ndarray) -> float:
    """The smallest multiple of :data:`GRID_STEP_M` that holds every offset in int8.

    The small tolerance keeps the step of already quantised offsets (whose largest is exactly
    127 steps up to float rounding) from rising to the next multiple, so re-encoding is idempotent.
    """
    largest = float(np.max(np.abs(offsets))) if offsets.size else 0.0
    k = max(1, int(np.ceil(largest / (_INT8_MAX * GRID_STEP_M) - 1e-3)))
    return k * GRID_STEP_M


def encode_hand_points(points: np.ndarray, keypoints: np.ndarray, joint: np.ndarray) -> tuple[np.ndarray, float]:
    """(N, M, 3) points → (int8 offsets from ``keypoints[:, joint]``, the step in metres)."""
    d = np.asarray(points, np.float32) - np.asarray(keypoints, np.float32)[:, joint]
    step = offset_step(d)
    q = np.rint(d / np.float32(step))
    return np.clip(q, -_INT8_MAX, _INT8_MAX).astype(np.int8), step


def decode_hand_points(offsets: np.ndarray, keypoints: np.ndarray, joint: np.ndarray, step: float) -> np.ndarray:
    """The stored form back to (N, M, 3) float32 points."""
    return np.asarray(keypoints, np.float32)[:, joint] + offsets.astype(np.float32) * np.float32(step)


def quantize_hand_points(points: np.ndarray, keypoints: np.ndarray, joint: np.ndarray) -> np.ndarray:
    """``points`` moved onto the stored grid: what saving and loading them gives back.

    Rounding onto a coarser step can pull the largest offset back under the boundary that made the
    step coarser (an offset of 1.001 × 127 × 3 steps of 0.25 mm takes the 1 mm grid, on which the
    largest rounds to 95 steps, which fit the 0.75 mm one), and saving would then pick the finer step
    and move the points again. So this repeats until saving would keep the step; the step only ever falls, so
    that takes at most a few rounds, each moving a point by at most half a step.
    """
    q = np.asarray(points, np.float32)
    for _ in range(_INT8_MAX):
        offsets, step = encode_hand_points(q, keypoints, joint)
        q = decode_hand_points(offsets, keypoints, joint, step)
        if offset_step(q - np.asarray(keypoints, np.float32)[:, joint]) == step:
            return q
    raise AssertionError("the hand's quantisation step did not settle")  # the step falls each round: unreachable
