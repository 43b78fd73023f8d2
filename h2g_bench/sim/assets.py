"""Object meshes: loading, validation, CoACD convex decomposition (cached) and MJCF assets.

MuJoCo collides a mesh geom as its convex hull, so a non-convex object (a mug, a torus, a toy
excavator) needs a convex decomposition for collision, with the original mesh as a visual-only
geom. Decompositions are cached on disk by the mesh's content hash, so each object is decomposed
once per machine (``$H2G_BENCH_CACHE``, default ``~/.cache/h2g-bench``).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np
import trimesh

from h2g_bench.data.io import atomic_write_bytes

MIN_EXTENT = 0.005  # m
MAX_EXTENT = 0.60  # m; anything larger is almost surely in millimetres
SUPPORTED = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")

# CoACD settings (toolchain notes: ~1 s for a 2k-face torus, ~0.1 s for a convex mesh).
COACD_PARAMS = dict(threshold=0.08, max_convex_hull=12, preprocess_mode="auto", mcts_iterations=60,
                    mcts_max_depth=2, resolution=1000, seed=0)


class MeshError(ValueError):
    """An object mesh cannot be used. The message names the file."""


def cache_dir() -> Path:
    root = Path(os.environ.get("H2G_BENCH_CACHE", Path.home() / ".cache" / "h2g-bench"))
    root.mkdir(parents=True, exist_ok=True)
    return root


def load_mesh(path: str | os.PathLike, repair: bool = True) -> trimesh.Trimesh:
    """Load any mesh file trimesh reads and validate it for simulation."""
    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: mesh file not found")
    if path.suffix.lower() not in SUPPORTED:
        raise MeshError(f"{path}: unsupported mesh format '{path.suffix}' (use one of {', '.join(SUPPORTED)})")
    try:
        loaded = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # trimesh raises many types for broken files
        raise MeshError(f"{path}: cannot be read as a mesh ({type(e).__name__}: {e})") from e
    return validate_mesh(loaded, path, repair=repair)


def validate_mesh(mesh: trimesh.Trimesh, name: str | os.PathLike = "<mesh>", repair: bool = True) -> trimesh.Trimesh:
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) < 4:
        raise MeshError(f"{name}: contains no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshError(f"{name}: has non-finite vertex coordinates")
    ext = mesh.extents
    if np.min(ext) < 1e-6 or np.linalg.matrix_rank(mesh.vertices - mesh.vertices.mean(0), tol=1e-7) < 3:
        raise MeshError(f"{name}: is degenerate (flat or a line; extents {np.round(ext, 6).tolist()})")
    if np.max(ext) > MAX_EXTENT or np.max(ext) < MIN_EXTENT:
        raise MeshError(
            f"{name}: largest extent {np.max(ext):.4g} m is outside [{MIN_EXTENT}, {MAX_EXTENT}] m "
            "(units must be metres)"
        )
    if not mesh.is_watertight and repair:
        mesh = mesh.copy()
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_normals(mesh)
    if not mesh.is_watertight:
        raise MeshError(f"{name}: is not watertight and could not be repaired (volume and mass are undefined)")
    if mesh.volume <= 0:
        mesh = mesh.copy()
        mesh.invert()
    return mesh


def mesh_hash(mesh: trimesh.Trimesh) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(np.round(mesh.vertices, 9)).tobytes())
    h.update(np.ascontiguousarray(mesh.faces.astype(np.int64)).tobytes())
    h.update(json.dumps(COACD_PARAMS, sort_keys=True).encode())
    return h.hexdigest()[:24]


def convex_decomposition(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """CoACD hulls of ``mesh``, cached on disk by content hash."""
    key = mesh_hash(mesh)
    path = cache_dir() / "coacd" / f"{key}.npz"
    if path.exists():
        try:
            with np.load(path) as z:
                n = int(z["n"])
                return [trimesh.Trimesh(z[f"v{i}"], z[f"f{i}"], process=False) for i in range(n)]
        except Exception:
            path.unlink(missing_ok=True)  # corrupt cache entry: recompute
    if mesh.is_convex:
        hulls = [mesh.convex_hull]
    else:
        import coacd

        coacd.set_log_level("error")
        parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), **COACD_PARAMS)
        hulls = [trimesh.Trimesh(v, f, process=True).convex_hull for v, f in parts]
        hulls = [h for h in hulls if h.volume > 1e-9] or [mesh.convex_hull]
    buf = io.BytesIO()
    np.savez(buf, n=len(hulls), **{f"v{i}": h.vertices for i, h in enumerate(hulls)},
             **{f"f{i}": h.faces for i, h in enumerate(hulls)})
    atomic_write_bytes(path, buf.getvalue())
    return hulls


def obj_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Wavefront OBJ text of a mesh (vertices + faces), deterministic."""
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces]
    return ("\n".join(lines) + "\n").encode()
