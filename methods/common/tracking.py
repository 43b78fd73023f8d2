"""Object poses from the demonstration's observed point tracks (what MimicFunc and 3DFlowAction see).

Both baselines lift tracked object points to 3-D (CoTracker + a depth camera in the originals) and
recover the object's rigid motion. Per frame, the pose whose tracked model points best explain what
was observed (robust least squares, warm-started from the previous frame):

- the reported 2-D tracks (pixel residuals), and
- where the capture was RGB-D (``object_tracks_depth``, generator revision 4 on) and ``use_depth``,
  the depth reading at each track (residual along the optical axis, converted to pixels at that
  depth: 1 px ≈ Z / f metres), the lift the originals do. Revisions ≤ 3 have no depth: the model's
  shape alone constrains the depth direction (monocular PnP), weakly for a small object.

This keeps exactly the failure the paper attributes to these methods: a track that drifts while its
point is occluded (the tracker's reported visibility is itself wrong ~10% of the time) pulls the pose
away, most under the rotations and flips that hide half of the object; depth read where a drifted
track landed is wrong too.

Each frame is warm-started from a constant-velocity prediction (the previous frame's motion
repeated), and ``prior_*`` are weak pixel-equivalent penalties on the departure from it; they keep
the depth direction from wandering without making a steady motion lag.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from h2g_bench.batched_map import batched_map
from h2g_bench.geometry import axis_angle_to_matrix, make_pose, project_to_so3, transform_points
from h2g_bench.sim.cameras import project

MIN_VISIBLE = 4  # tracks needed to update a pose (6 unknowns, 2 equations per track)


def track_object_poses(demo, frames: np.ndarray, tracks: np.ndarray | None = None, *, use_depth: bool = True,
                       huber_px: float = 4.0, prior_px_per_rad: float = 10.0, prior_px_per_m: float = 100.0) -> np.ndarray:
    """World object poses (len(frames), 4, 4) at hand frames ``frames`` (increasing, the first one
    before the object moves), from the tracks with indices ``tracks`` into ``object_track_ids``
    (all when None), with their depth readings where the Demo has them and ``use_depth``. Frames
    where fewer than :data:`MIN_VISIBLE` tracks are reported visible keep the previous pose, as a
    tracker-based pipeline would."""
    ids = np.asarray(demo.object_track_ids)
    sel = np.arange(len(ids)) if tracks is None else np.asarray(tracks)
    X = np.asarray(demo.object_points, dtype=float)[ids[sel]]
    uv = np.asarray(demo.object_tracks_2d, dtype=float)[:, sel]
    vis = np.asarray(demo.track_visibility, dtype=bool)[:, sel]
    depth = getattr(demo, "object_tracks_depth", None) if use_depth else None
    depth = None if depth is None else np.asarray(depth, dtype=float)[:, sel]
    K, T_wc = np.asarray(demo.camera_K, dtype=float), np.asarray(demo.camera_T_world_cam, dtype=float)
    f_px = float(K[0, 0])
    T = np.asarray(demo.object_pose_start, dtype=float)
    vel_R, vel_t = np.eye(3), np.zeros(3)  # constant-velocity motion model: last frame's motion
    out = np.empty((len(frames), 4, 4))
    w = np.array([prior_px_per_rad] * 3 + [prior_px_per_m] * 3)
    for n, f in enumerate(frames):
        m = vis[f]
        if n > 0 and m.sum() >= MIN_VISIBLE:
            Xm, obs = X[m], uv[f, m]
            T0 = make_pose(vel_R @ T[:3, :3], T[:3, 3] + vel_t)  # the prediction the prior is centred on
            d = np.full(len(Xm), np.nan) if depth is None else depth[f, m]
            has_d = np.isfinite(d)
            d_scale = f_px / np.where(has_d, d, 1.0)[has_d]  # pixels per metre of depth at each reading

            def residuals(X, Xm=Xm, obs=obs, T0=T0, d=d, has_d=has_d, d_scale=d_scale):
                """(B, 6) pose corrections → (B, m) residuals, each row as it is computed alone
                (the finite-difference Jacobian evaluates its 6 points in one call)."""
                Tn = make_pose(axis_angle_to_matrix(X[:, :3]) @ T0[:3, :3], T0[:3, 3] + X[:, 3:])
                pix, z = project(transform_points(Tn, Xm), K, T_wc)
                return np.concatenate([(pix - obs).reshape(len(X), -1), (z[:, has_d] - d[has_d]) * d_scale, w * X],
                                      axis=1)

            x = least_squares(lambda x, f=residuals: f(x[None])[0], np.zeros(6), loss="soft_l1", f_scale=huber_px,
                              max_nfev=60, workers=batched_map(residuals)).x
            # re-orthonormalised: the constant-velocity product R_n R_{n-1}ᵀ R_n would otherwise
            # amplify rounding error geometrically over a long sequence
            Tn = make_pose(project_to_so3(axis_angle_to_matrix(x[:3]) @ T0[:3, :3]), T0[:3, 3] + x[3:])
            vel_R, vel_t = Tn[:3, :3] @ T[:3, :3].T, Tn[:3, 3] - T[:3, 3]
            T = Tn
        out[n] = T
    return out


__all__ = ["MIN_VISIBLE", "track_object_poses"]
