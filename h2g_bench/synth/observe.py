"""Observation models: what a hand estimator and a 2-D point tracker would report.

Kept apart from ``truth/*``. Magnitudes (reference ``hand-and-perception-facts.md`` §5–6):

- Hand articulation error after alignment 5–8 mm (WiLoR PA-MPJPE 5.5 mm FreiHAND, 7.5 mm HO3D),
  larger under hand–object occlusion (+36 % FreiHAND → HO3D); frame-to-frame jitter ~5 mm/frame².
- RGB-D placement of the estimated mesh: a slowly varying offset, larger along the camera's depth
  axis (depth noise σ(Z) ≈ 3 · Z² · s / (f · B) plus ~10 mm skin-to-surface bias).
- Missed detections (≈2 % of frames): the frame is flagged invalid and filled by interpolation.
- MANO's shape space comes from 31 adults, so a child's hand is reconstructed too large: the
  observed scale saturates at the adult lower bound (about 0.84 of the reference adult).
- Tracker (CoTracker-style): visible points with a few pixels of noise (δ_vis ≈ 0.75–0.8); while
  a point is hidden it freezes, snaps to the occluding hand and moves with it, or drifts to nearby
  visible surface (δ_occ ≈ 0.4); on reappearance it relocks with probability 0.5, else it keeps
  an offset; ≈10 % of visibility flags are wrong (OA ≈ 0.9).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from h2g_bench.geometry import axis_angle_to_matrix, transform_points
from h2g_bench.sim.cameras import project
from h2g_bench.synth.motion import smooth_noise

CONTACT_DMAX = 0.02  # m: the contact map's maximum interaction radius (appendix: "typical finger range")
CONTACT_THRESHOLD = 0.005  # m: hand points closer than this to the object form the contact region (appendix d^h)
MIN_ADULT_SCALE = 0.84  # the smallest hand scale an adult-trained estimator reconstructs


@dataclass(frozen=True)
class EstimatorNoise:
    articulation_mm: float = 6.0
    jitter_mm: float = 2.5
    placement_lateral_mm: float = 4.0
    placement_depth_mm: float = 10.0
    occlusion_gain: float = 0.6  # relative error increase when the object fully hides the hand
    miss_rate: float = 0.02


@dataclass(frozen=True)
class PoseTrackerNoise:
    """Errors of a model-based 6-D pose tracker on RGB-D (FoundationPose, Wen et al., CVPR 2024,
    arXiv 2312.08344; the paper's capture uses it through FoundationPose++).

    Calibrated on the AUC of ADD over 0–10 cm that FoundationPose reports, read as a mean error
    (AUC ≈ 1 − mean ADD / 10 cm while errors stay under 10 cm): model-based tracking on YCB-Video
    (Table 5) ADD 96.0 → ≈ 4 mm on mostly static, unoccluded objects; on YCBInEOAT (Table 4,
    objects manipulated and partly hidden by a robot's gripper) ADD 93.1 → ≈ 7 mm. With these σ an
    unoccluded report has a mean ADD of ≈ 4 mm on a 4 cm-radius object (translation ≈ 3.3 mm mean,
    rotation 2.6° RMS); the occlusion gain brings a report after a hand held the object ≈ 30 %
    hidden to ≈ 6–7 mm. ``benchmarks/pose_tracker.py`` prints the ADD the generated episodes carry.
    """

    lateral_mm: float = 1.5  # σ per axis across the optical axis
    depth_mm: float = 3.0  # σ along the optical axis (depth noise dominates, as for the hand estimate)
    rotation_deg: float = 1.5  # σ per axis of the rotation-error vector
    occlusion_gain: float = 2.0  # relative error increase when the hand hides the whole object


def observe_object_pose(T_true: np.ndarray, T_world_cam: np.ndarray, occlusion: float, rng: np.random.Generator,
                        noise: PoseTrackerNoise) -> np.ndarray:
    """The pose a 6-D tracker reports for an object truly at ``T_true`` (world frame).

    A registration error, not jitter: one draw per reported pose, a translation error larger along
    the camera's optical axis than across it and a rotation error about a random axis (both
    Gaussian), scaled by ``1 + occlusion_gain · occlusion`` where ``occlusion`` is the share of the
    object hidden by the hand while the tracker followed it.
    """
    gain = 1.0 + noise.occlusion_gain * float(occlusion)
    cam_R = T_world_cam[:3, :3]
    t_cam = rng.normal(size=3) * np.array([noise.lateral_mm, noise.lateral_mm, noise.depth_mm]) / 1000.0
    rot = rng.normal(size=3) * np.radians(noise.rotation_deg)
    out = np.array(T_true, dtype=float, copy=True)
    out[:3, :3] = axis_angle_to_matrix(gain * rot) @ out[:3, :3]
    out[:3, 3] += gain * (cam_R @ t_cam)
    return out


def _past(bound: float) -> float:
    """A nearest-neighbour query's ``distance_upper_bound`` for a caller that only uses distances below
    ``bound``: a little past it, so that every distance up to ``bound`` is found as the unbounded query finds
    it (the same nearest point, the same arithmetic) and the rest come back as inf, which the caller maps as
    it maps any distance past ``bound``. The tree then skips the far branches: half the query's time."""
    return float(bound) * (1.0 + 1e-6) + 1e-12


def contact_map(object_points_world: np.ndarray, hand_points_world: np.ndarray, d_max: float = CONTACT_DMAX) -> np.ndarray:
    """m_j = clip(1 − d_j / d_max, 0, 1), d_j = distance from object point j to the nearest hand point."""
    d, _ = cKDTree(hand_points_world).query(object_points_world, distance_upper_bound=_past(d_max))
    return np.clip(1.0 - d / d_max, 0.0, 1.0)


def hand_contact_centre(hand_points_world: np.ndarray, object_points_world: np.ndarray,
                        threshold: float = CONTACT_THRESHOLD) -> np.ndarray | None:
    """Centroid of the hand points within ``threshold`` of the object (appendix Eq. for d^h)."""
    d, _ = cKDTree(object_points_world).query(hand_points_world, distance_upper_bound=_past(threshold))
    near = d < threshold
    if not np.any(near):
        return None
    return hand_points_world[near].mean(axis=0)


def occlusion_fraction(hand_kp_world: np.ndarray, object_points_world: np.ndarray, K: np.ndarray,
                       T_world_cam: np.ndarray, radius_px: float = 10.0) -> float:
    """Share of hand joints hidden behind object points from the camera."""
    uv_h, z_h = project(hand_kp_world, K, T_world_cam)
    uv_o, z_o = project(object_points_world, K, T_world_cam)
    near = cKDTree(uv_o).query_ball_point(uv_h, radius_px)  # every joint's disc in one query: the same sets
    hidden = sum(1 for idx, zh in zip(near, z_h) if idx and np.min(z_o[idx]) < zh - 0.005)
    return hidden / len(uv_h)


def observe_hand(true_points: np.ndarray, true_kp: np.ndarray, point_joint: np.ndarray, wrist_pose: np.ndarray,
                 occlusion: np.ndarray, T_world_cam: np.ndarray, rng: np.random.Generator,
                 noise: EstimatorNoise, scale_ratio: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noisy hand points / keypoints as an RGB-D hand-estimator pipeline reports them.

    ``point_joint`` maps every surface point to the joint it moves with, so articulation noise
    moves skin and skeleton together. ``scale_ratio`` (observed / true hand scale) models the
    estimator's shape prior; the rescaling is about the wrist.
    """
    n, nj = true_kp.shape[:2]
    gain = 1.0 + noise.occlusion_gain * occlusion[:, None, None]
    art = smooth_noise(rng, n, nj * 3, noise.articulation_mm / 1000.0, n_modes=6).reshape(n, nj, 3)
    art += rng.normal(scale=noise.jitter_mm / 1000.0, size=(n, nj, 3))
    art[:, 0] = 0.0  # the wrist carries the placement error instead
    art *= gain
    cam_R = T_world_cam[:3, :3]
    place_cam = smooth_noise(rng, n, 3, 1.0, n_modes=3) * np.array(
        [noise.placement_lateral_mm, noise.placement_lateral_mm, noise.placement_depth_mm]) / 1000.0
    place = place_cam @ cam_R.T
    wrist = wrist_pose[:, :3, 3]
    kp = wrist[:, None] + scale_ratio * (true_kp - wrist[:, None]) + art + place[:, None]
    pts = wrist[:, None] + scale_ratio * (true_points - wrist[:, None]) + art[:, point_joint] + place[:, None]
    valid = rng.random(n) >= noise.miss_rate
    valid[0] = valid[-1] = True
    if not valid.all():  # missed detections: the pipeline interpolates the neighbouring frames
        good = np.flatnonzero(valid)
        for i in np.flatnonzero(~valid):
            a = good[good < i].max()
            b = good[good > i].min()
            f = (i - a) / (b - a)
            kp[i] = (1 - f) * kp[a] + f * kp[b]
            pts[i] = (1 - f) * pts[a] + f * pts[b]
    return pts, kp, valid


TRACKER_DRAWS = ("per_track", "per_frame")


def track_points(object_points: np.ndarray, object_normals: np.ndarray, track_ids: np.ndarray,
                 object_poses: np.ndarray, hand_points_world: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray,
                 rng: np.random.Generator, pixel_sigma: float = 2.0,
                 draws: str = "per_track") -> tuple[np.ndarray, np.ndarray]:
    """2-D tracks (N, K, 2) and reported visibility (N, K) for the chosen object points.

    A visible track reports its pixel with Gaussian noise (and, when it reappears, either relocks or
    keeps the offset it had drifted to); a hidden one freezes, follows the hand's image motion or
    drifts toward the nearest visible track, as point trackers fail under occlusion; 10 % of the
    reported visibility flags are wrong. ``draws`` is only the order of the random draws:
    ``"per_track"`` (every listed revision's bytes) draws track by track within a frame,
    ``"per_frame"`` (GeneratorConfig.tracker_draws, draft revision 6) each kind of draw for a frame's
    tracks at once — the same process, a tenth of the time (a per-track loop was 4 % of generating a
    training episode).
    """
    if draws not in TRACKER_DRAWS:
        raise ValueError(f"track_points: draws must be one of {TRACKER_DRAWS}, got {draws!r}")
    n = len(object_poses)
    local = object_points[track_ids]
    normals = object_normals[track_ids]
    cam_pos = T_world_cam[:3, 3]
    out = np.empty((n, len(track_ids), 2))
    vis_true = np.zeros((n, len(track_ids)), dtype=bool)
    for i in range(n):
        pw = transform_points(object_poses[i], local)
        nw = normals @ object_poses[i, :3, :3].T
        uv, z = project(pw, K, T_world_cam)
        facing = np.sum(nw * (cam_pos - pw), axis=1) > 0
        uv_h, z_h = project(hand_points_world[i], K, T_world_cam)
        tree = cKDTree(uv_h)
        d, j = tree.query(uv, distance_upper_bound=6.0)
        hidden_by_hand = np.isfinite(d) & (z_h[np.minimum(j, len(z_h) - 1)] < z - 0.003)
        vis_true[i] = facing & ~hidden_by_hand & (z > 0)
        out[i] = uv
    tracker = _tracker_per_frame if draws == "per_frame" else _tracker_per_track
    est = tracker(out, vis_true, hand_points_world, K, T_world_cam, rng, pixel_sigma)
    flip = rng.random(vis_true.shape) < 0.10
    return est, vis_true ^ flip


def _tracker_per_track(out: np.ndarray, vis_true: np.ndarray, hand_points_world: np.ndarray, K: np.ndarray,
                       T_world_cam: np.ndarray, rng: np.random.Generator, pixel_sigma: float) -> np.ndarray:
    """:func:`track_points`' tracker with ``draws="per_track"`` (every listed revision's bytes): the
    dynamics track by track within each frame, drawing as each track needs."""
    est = np.empty_like(out)
    offset = np.zeros((out.shape[1], 2))
    mode = np.zeros(out.shape[1], dtype=int)  # 0 freeze, 1 follow hand, 2 drift to visible
    for i in range(len(out)):
        # once per frame for all its tracks (once per track, they were a tenth of a kept episode's generation
        # time): the hand's image motion since the frame before, and the visible tracks
        if i > 0:
            motion = project(hand_points_world[i].mean(0), K, T_world_cam)[0] - \
                project(hand_points_world[i - 1].mean(0), K, T_world_cam)[0]
        visible = np.flatnonzero(vis_true[i])
        for k in range(out.shape[1]):
            if vis_true[i, k]:
                if i > 0 and not vis_true[i - 1, k]:  # reappearance: relock or keep an offset
                    offset[k] = 0.0 if rng.random() < 0.5 else est[i - 1, k] - out[i, k]
                est[i, k] = out[i, k] + offset[k] + rng.normal(scale=pixel_sigma, size=2)
            else:
                if i == 0:
                    est[i, k] = out[i, k]
                    continue
                if vis_true[i - 1, k]:
                    mode[k] = rng.choice(3, p=[0.4, 0.35, 0.25])
                prev = est[i - 1, k]
                if mode[k] == 0:
                    est[i, k] = prev
                elif mode[k] == 1:  # follow the hand's image motion
                    est[i, k] = prev + motion
                else:  # drift toward the nearest visible tracked point
                    if len(visible):
                        tgt = out[i, visible[np.argmin(np.linalg.norm(out[i, visible] - prev, axis=1))]]
                        est[i, k] = prev + 0.3 * (tgt - prev)
                    else:
                        est[i, k] = prev
    return est


def _tracker_per_frame(out: np.ndarray, vis_true: np.ndarray, hand_points_world: np.ndarray, K: np.ndarray,
                       T_world_cam: np.ndarray, rng: np.random.Generator, pixel_sigma: float) -> np.ndarray:
    """:func:`track_points`' tracker with ``draws="per_frame"``: the per-track dynamics, frame by frame
    with the tracks as arrays. Each frame draws the reappearing tracks' relock coins, then the visible
    tracks' pixel noise, then the newly hidden tracks' failure modes, each in track order."""
    est = np.empty_like(out)
    offset = np.zeros((out.shape[1], 2))
    mode = np.zeros(out.shape[1], dtype=int)  # 0 freeze, 1 follow hand, 2 drift to visible
    centre = project(hand_points_world.mean(axis=1), K, T_world_cam)[0]  # the hand's image position per frame
    for i in range(len(out)):
        vis = vis_true[i]
        seen = np.flatnonzero(vis)
        if i == 0:
            est[0] = out[0]
            est[0, seen] += rng.normal(scale=pixel_sigma, size=(len(seen), 2))
            continue
        back = np.flatnonzero(vis & ~vis_true[i - 1])  # reappearance: relock or keep an offset
        keep = rng.random(len(back)) >= 0.5
        offset[back] = np.where(keep[:, None], est[i - 1, back] - out[i, back], 0.0)
        est[i, seen] = out[i, seen] + offset[seen] + rng.normal(scale=pixel_sigma, size=(len(seen), 2))
        lost = np.flatnonzero(~vis & vis_true[i - 1])
        mode[lost] = rng.choice(3, size=len(lost), p=[0.4, 0.35, 0.25])
        hidden = np.flatnonzero(~vis)
        prev = est[i - 1, hidden]
        m = mode[hidden]
        res = prev.copy()
        res[m == 1] += centre[i] - centre[i - 1]  # follow the hand's image motion
        drift = np.flatnonzero(m == 2)
        if len(drift) and len(seen):  # toward the nearest visible tracked point
            pts = out[i, seen]
            tgt = pts[np.argmin(np.linalg.norm(prev[drift, None, :] - pts[None], axis=2), axis=1)]
            res[drift] = prev[drift] + 0.3 * (tgt - prev[drift])
        est[i, hidden] = res
    return est


@dataclass(frozen=True)
class DepthNoise:
    """A stereo RGB-D camera's depth error (RealSense D4xx class).

    σ(Z) = max(floor, k · Z²): the quadratic growth of stereo depth error (Intel's model
    RMS = Z²·s / (f·B)), at the level *measured* on a D415 rather than the model's (plane residual
    σ 4.7 mm at 1 m and 0.35 mm at 0.2 m, Carfagni et al., Sensors 2019; reference
    ``hand-and-perception-facts.md``: measurements run 3–5× the model). ``dropout`` is the share of
    otherwise valid pixels with no depth (stereo holes at edges and on dark or shiny surfaces;
    an assumption, not a measured figure).
    """

    k_mm_per_m2: float = 4.7
    floor_mm: float = 0.35
    dropout: float = 0.02

    def sigma_m(self, z: np.ndarray) -> np.ndarray:
        return np.maximum(self.floor_mm, self.k_mm_per_m2 * np.asarray(z, dtype=float) ** 2) / 1000.0


def splat_radius_px(object_points: np.ndarray, K: np.ndarray, depth_m: float) -> float:
    """Pixel radius within which a surface sample covers a pixel: 1.5 × the mean spacing of the
    samples, seen at ``depth_m`` (at least 2 px)."""
    d, _ = cKDTree(object_points).query(object_points, k=2)
    return max(2.0, 1.5 * float(K[0, 0]) * float(np.mean(d[:, 1])) / depth_m)


def depth_at_pixels(pixels: np.ndarray, object_points_world: np.ndarray, hand_points_world: np.ndarray,
                    K: np.ndarray, T_world_cam: np.ndarray, table_z: float, radius_px: float,
                    rng: np.random.Generator, noise: DepthNoise) -> np.ndarray:
    """Depth (along the optical axis, m) that the camera reads at ``pixels`` (K, 2) of one frame, NaN
    where it gives none for the object.

    The depth image is the front-most of the object's and the hand's surface samples splatted at
    ``radius_px`` and the table plane. As a tracking pipeline reads depth inside the object's
    segmentation mask, a pixel whose front surface is the hand or the table is invalid (NaN), as is
    a dropped pixel; a valid reading is the object's front surface plus σ(Z) Gaussian noise.
    """
    uv_o, z_o = project(object_points_world, K, T_world_cam)
    uv_h, z_h = project(hand_points_world, K, T_world_cam)
    front_o = _front_depth(pixels, uv_o, z_o, radius_px)
    front_h = _front_depth(pixels, uv_h, z_h, radius_px)
    # the table plane along each pixel's ray (z_cam where the ray meets z = table_z)
    rays = np.concatenate([(pixels - K[:2, 2]) / np.diag(K)[:2], np.ones((len(pixels), 1))], axis=1) @ T_world_cam[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        z_table = np.where(rays[:, 2] < 0, (table_z - T_world_cam[2, 3]) / rays[:, 2], np.inf)
    on_object = np.isfinite(front_o) & (front_o <= np.fmin(front_h, z_table) + 1e-3)
    z = np.where(on_object, front_o, 1.0)
    out = z + rng.normal(size=len(pixels)) * noise.sigma_m(z)
    dropped = rng.random(len(pixels)) < noise.dropout
    return np.where(on_object & ~dropped, out, np.nan)


FRONT_LAYER_M = 0.01  # samples within this of the nearest one belong to the front surface at a pixel


def _front_depth(pixels: np.ndarray, uv: np.ndarray, z: np.ndarray, radius_px: float) -> np.ndarray:
    """Depth of the front surface at each pixel (inf: nothing there): of the samples projected within
    ``radius_px``, those within :data:`FRONT_LAYER_M` of the nearest (what hides the rest), and of
    those the one projected closest to the pixel — so a slanted surface reads its depth at the pixel,
    not its nearest point in the disc."""
    ok = z > 0
    out = np.full(len(pixels), np.inf)
    if not ok.any():
        return out
    uv_ok, zo = uv[ok], z[ok]
    hits = cKDTree(uv_ok).query_ball_point(pixels, radius_px)
    # All pixels at once (a per-pixel loop of small NumPy calls was 9 % of generating an episode), with
    # each pixel's arithmetic as it was: the nearest depth of its samples (a minimum: exact), the front
    # layer within FRONT_LAYER_M of it, and of those the first, in the tree's order, projected nearest.
    lens = np.fromiter(map(len, hits), dtype=np.int64, count=len(hits))
    if not lens.any():
        return out
    flat = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.int64, count=int(lens.sum()))
    has = np.flatnonzero(lens)
    starts = np.concatenate([[0], np.cumsum(lens[has])[:-1]])
    group = np.repeat(np.arange(len(has)), lens[has])
    zf = zo[flat]
    front = zf <= (np.minimum.reduceat(zf, starts) + FRONT_LAYER_M)[group]
    dist = np.where(front, np.linalg.norm(uv_ok[flat] - pixels[has[group]], axis=1), np.inf)
    nearest = dist == np.minimum.reduceat(dist, starts)[group]
    first = np.flatnonzero(nearest)
    _, at = np.unique(group[first], return_index=True)  # the first nearest of each pixel
    out[has] = zf[first[at]]
    return out
