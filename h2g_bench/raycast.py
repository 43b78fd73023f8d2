"""Ray casts against a mesh: trimesh's own ray–triangle test, with its broad phase in one R-tree query.

trimesh (``trimesh.ray.ray_triangle``, the caster used without Embree) finds each ray's candidate
triangles by one R-tree query per ray, and collects the answer one id at a time through rtree's Python
generator. A generated object's hand-first grasps cast ~75 rays a call, thousands of calls: that loop
was about 10 % of revision 5's generation time (a profile of `full`'s training objects 100–103). rtree's
bulk query (``Index.intersection_v``) answers every ray's box at once in C, with each box's ids in the
order its own query yields them, so the candidate arrays — and so every hit, location and its order —
are the ones trimesh computes (``tests/test_generator_fast_paths.py`` compares them).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import numpy as np
import trimesh
from trimesh.ray import ray_triangle

_lock = threading.Lock()
_trimesh_candidates = ray_triangle.ray_triangle_candidates


def bulk_ray_candidates(ray_origins: np.ndarray, ray_directions: np.ndarray, tree) -> tuple[np.ndarray, np.ndarray]:
    """``trimesh.ray.ray_triangle.ray_triangle_candidates``'s (triangle ids, ray ids), from one bulk query."""
    bounding = ray_triangle.ray_bounds(ray_origins=ray_origins, ray_directions=ray_directions, bounds=tree.bounds)
    if len(bounding) == 0:
        return _trimesh_candidates(ray_origins, ray_directions, tree)
    ids, counts = tree.intersection_v(bounding[:, :3], bounding[:, 3:])
    ray_id = np.repeat(np.arange(len(bounding), dtype=np.int64), counts.astype(np.int64))
    return ids.astype(np.int64), ray_id


@contextlib.contextmanager
def _bulk_broad_phase() -> Iterator[None]:
    # trimesh's caster calls its module's candidate function by name: swapped for the duration only (the
    # two return the same arrays, so a thread that reads either computes the same hits)
    with _lock:
        ray_triangle.ray_triangle_candidates = bulk_ray_candidates
        try:
            yield
        finally:
            ray_triangle.ray_triangle_candidates = _trimesh_candidates


def intersects_location(mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray,
                        multiple_hits: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``mesh.ray.intersects_location(origins, directions, multiple_hits=…)``: (locations, ray ids,
    triangle ids), the same arrays, faster. A mesh whose caster is not trimesh's own (Embree) is asked
    directly."""
    if not isinstance(mesh.ray, ray_triangle.RayMeshIntersector) or not hasattr(mesh.triangles_tree, "intersection_v"):
        return mesh.ray.intersects_location(origins, directions, multiple_hits=multiple_hits)
    with _bulk_broad_phase():
        return mesh.ray.intersects_location(origins, directions, multiple_hits=multiple_hits)
