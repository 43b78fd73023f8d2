"""A map-like callable that evaluates scipy's finite-difference points in one vectorised call.

SciPy's optimisers estimate a gradient by calling the objective once per coordinate (``2-point``:
``n`` extra calls per gradient), and take ``workers=`` — "a map-like callable, evaluated as
``workers(fun, iterable)``" — to spread those calls. When the objective has a vectorised twin that
takes a batch of points, handing it the whole iterable at once gives the very same numbers (every
entry of the batch is computed with the same operations as one call: the caller tests this) in a
fraction of the time: ``computed``'s orientation refinement makes ~120 calls per gradient.

Only the points are taken from scipy; step sizes, evaluation counts and the optimiser's path are
scipy's own, so ``minimize(f, x0, options={"workers": batched_map(f_batch)})`` follows exactly the
path of ``minimize(f, x0)``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np


def batched_map(batch_fn: Callable[[np.ndarray], np.ndarray]) -> Callable[[Any, Iterable[np.ndarray]], list[np.ndarray]]:
    """``workers=`` for scipy: ``batch_fn`` (B, n) → (B,) (a scalar objective, ``minimize``) or
    (B, m) (residuals, ``least_squares``) stands in for the function on all points.

    ``batch_fn`` must compute each row exactly as it would alone: elementwise operations, sums
    along a row, products of small stacked matrices; not a BLAS product across the batch axis
    (``X @ A`` may pick another kernel for another B, and so other rounding).
    """

    def evaluate(_fun: Any, points: Iterable[np.ndarray]) -> list[np.ndarray]:
        X = np.stack([np.asarray(x, dtype=float) for x in points])
        return [np.atleast_1d(v) for v in np.asarray(batch_fn(X), dtype=float)]

    return evaluate
