"""A grid signed-distance field of a watertight mesh (positive outside, negative inside).

Hand placement in the generator, the grasp sampler's collision check and the penetration loss
L_pen of the paper's Eq. 3 all need many signed-distance queries; exact mesh queries cost ~20 µs a
point, the grid costs ~0.2 µs after a one-off build (~0.1 s per object at 2 mm, median).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np
import trimesh
from scipy import ndimage

from h2g_bench.surface_voxels import voxelize_surface

try:  # map_coordinates' own C routine, without the wrapper's checks and dispatch (~40 % of a query)
    from scipy.ndimage import _nd_image
    from scipy.ndimage._ni_support import _extend_mode_to_code

    _NEAREST = _extend_mode_to_code("nearest")
except ImportError:  # pragma: no cover - a SciPy that moved them: the public call computes the same
    _nd_image = None


def _interpolate(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``ndimage.map_coordinates(values, idx, order=1, mode="nearest")`` for a float grid and (3, n)
    float64 coordinates: the very routine it calls for order 1 (no spline prefilter, no padding)."""
    if _nd_image is None or idx.ndim != 2 or idx.shape[1] == 0:
        return ndimage.map_coordinates(values, idx, order=1, mode="nearest")
    out = np.empty(idx.shape[1], dtype=values.dtype)
    _nd_image.geometric_transform(values, None, idx, None, None, out, 1, _NEAREST, 0.0, 0, None, None)
    return out


_SHARED: OrderedDict[tuple, GridSDF] = OrderedDict()
SHARED_SDFS = 8  # a runner worker plans an object's episodes one after another (the pool's affinity)


def shared_sdf(mesh: trimesh.Trimesh, pitch: float = 0.002, margin: float = 0.03) -> GridSDF:
    """The grid SDF of ``mesh``, built once per mesh content and kept (read-only) for the next plan on
    the same object: a method's planning builds one per episode otherwise (~0.2–0.4 s, most of a
    non-network plan's fixed cost). Same values as a fresh ``GridSDF(mesh)``, bit for bit."""
    h = hashlib.sha256(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    key = (h.hexdigest(), float(pitch), float(margin))
    sdf = _SHARED.pop(key, None)
    if sdf is None:
        sdf = GridSDF(mesh, pitch, margin)
        sdf.values.setflags(write=False)
    _SHARED[key] = sdf
    while len(_SHARED) > SHARED_SDFS:
        _SHARED.popitem(last=False)
    return sdf


class GridSDF:
    def __init__(self, mesh: trimesh.Trimesh, pitch: float = 0.002, margin: float = 0.03):
        self.pitch = float(pitch)
        # surface voxels (mesh.voxelized's, bit for bit, without its edge sort) + flood-filled interior
        vg = voxelize_surface(mesh, self.pitch).fill()
        occ = np.asarray(vg.matrix, dtype=bool)
        pad = int(np.ceil(margin / self.pitch))
        inside = np.pad(occ, pad)
        # a plain array: trimesh's TrackedArray would make every query's arithmetic re-wrap its results
        # (about 2 % of a profiled generation; the values are the same)
        self.origin = np.array(vg.transform[:3, 3] - pad * self.pitch)
        self.shape = np.array(inside.shape)
        self._last_cell = (self.shape - 1).astype(np.float64)  # the grid coordinates a query may reach
        outside_d = ndimage.distance_transform_edt(~inside) * pitch
        inside_d = ndimage.distance_transform_edt(inside) * pitch
        # half a voxel shifts the zero crossing onto the surface between voxel centres
        self.values = np.where(inside, -(inside_d - 0.5 * pitch), outside_d - 0.5 * pitch).astype(np.float32)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        q = (p.reshape(-1, 3) - self.origin) / self.pitch
        d = _interpolate(self.values, q.T)
        # outside the grid: distance to the box plus the boundary value (a lower bound)
        clipped = np.minimum(np.maximum(q, 0.0), self._last_cell)  # np.clip's arithmetic, without its wrapper
        if (clipped == q).all():
            # every point inside: the distance added is +0.0 for each, so this is d + 0.0 in float64, the
            # same bits as below without its norm
            out = d.astype(np.float64)
            out += 0.0
            return out.reshape(p.shape[:-1])
        e = (q - clipped) * self.pitch
        extra = np.sqrt(np.add.reduce(e * e, axis=1))  # np.linalg.norm(e, axis=1)'s own arithmetic
        return (d + extra).reshape(p.shape[:-1])

    def gradient(self, points: np.ndarray) -> np.ndarray:
        """∇d at the points (…, 3): the exact derivative of the trilinear interpolation ``__call__`` uses.

        Used where an optimiser needs the penetration term's derivative (the generator's hand fit).
        Outside the grid it is the boundary cell's (the lower-bound term there is not differentiated).
        """
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        idx = np.clip((p - self.origin) / self.pitch, 0.0, self.shape - 1.000001)
        i = np.floor(idx).astype(int)
        f = idx - i
        V = self.values
        x0, y0, z0 = i[:, 0], i[:, 1], i[:, 2]
        x1, y1, z1 = x0 + 1, y0 + 1, z0 + 1
        c = {(a, b, e): V[(x0, x1)[a], (y0, y1)[b], (z0, z1)[e]].astype(float)
             for a in (0, 1) for b in (0, 1) for e in (0, 1)}
        fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
        w = {0: (1 - fx, 1 - fy, 1 - fz), 1: (fx, fy, fz)}
        g = np.zeros_like(p)
        for b in (0, 1):
            for e in (0, 1):
                g[:, 0] += (c[1, b, e] - c[0, b, e]) * w[b][1] * w[e][2]
        for a in (0, 1):
            for e in (0, 1):
                g[:, 1] += (c[a, 1, e] - c[a, 0, e]) * w[a][0] * w[e][2]
        for a in (0, 1):
            for b in (0, 1):
                g[:, 2] += (c[a, b, 1] - c[a, b, 0]) * w[a][0] * w[b][1]
        return (g / self.pitch).reshape(np.shape(points))
