"""The simulated depth camera behind revision 4's RGB-D tracks (issue 19 item 4), on a scene built by
hand: a flat object 0.8 m in front of the camera, a hand 0.6 m in front covering its left half."""

from __future__ import annotations

import numpy as np
import pytest

from h2g_bench.sim.cameras import unproject
from h2g_bench.synth.observe import DepthNoise, depth_at_pixels, splat_radius_px

K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
T_WC = np.eye(4)  # the camera at the origin looking along world +z


def _plane(u0: float, u1: float, depth: float, step_px: float = 2.0) -> np.ndarray:
    u, v = np.meshgrid(np.arange(u0, u1, step_px), np.arange(180, 300, step_px))
    return unproject(np.stack([u.ravel(), v.ravel()], 1), np.full(u.size, depth), K, T_WC)


OBJECT = _plane(200, 440, 0.8)
HAND = _plane(200, 320, 0.6)


NO_DROPOUT = DepthNoise(dropout=0.0)


def _read(pixels, noise=NO_DROPOUT, seed=0):
    r = splat_radius_px(OBJECT - OBJECT.mean(0), K, 0.8)
    return depth_at_pixels(np.asarray(pixels, float), OBJECT, HAND, K, T_WC, table_z=-10.0, radius_px=r,
                           rng=np.random.default_rng(seed), noise=noise)


def test_a_visible_object_pixel_reads_its_depth_within_the_noise_model():
    noise = DepthNoise(dropout=0.0)
    pixels = np.stack([np.random.default_rng(1).uniform(340, 430, 500), np.random.default_rng(2).uniform(190, 290, 500)], 1)
    d = _read(pixels, noise)
    assert np.isfinite(d).all()
    sigma = float(noise.sigma_m(0.8))
    assert sigma == pytest.approx(4.7e-3 * 0.8 ** 2)  # the D415 level: 4.7 mm at 1 m, quadratic
    assert np.all(np.abs(d - 0.8) < 5 * sigma)
    assert abs(np.std(d) - sigma) < 0.15 * sigma and abs(np.mean(d) - 0.8) < 0.5e-3


def test_a_pixel_where_the_hand_hides_the_object_or_nothing_is_there_has_no_reading():
    d = _read([[250.0, 240.0], [300.0, 200.0], [100.0, 100.0], [600.0, 400.0]])
    assert np.isnan(d).all()


def test_the_table_in_front_masks_the_object_and_dropout_removes_the_declared_share():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking down world −z from z = 0
    obj = OBJECT * [1, -1, -1]  # the same plane, now below the camera at z = −0.8
    px = np.array([[400.0, 240.0]] * 4000)
    r = splat_radius_px(obj - obj.mean(0), K, 0.8)
    seen = depth_at_pixels(px, obj, HAND[:1] + 99, K, T, table_z=-0.9, radius_px=r, rng=np.random.default_rng(0),
                           noise=DepthNoise(dropout=0.05))
    assert abs(np.isnan(seen).mean() - 0.05) < 0.015  # table behind the object: only dropouts
    hidden = depth_at_pixels(px[:10], obj, HAND[:1] + 99, K, T, table_z=-0.7, radius_px=r,
                             rng=np.random.default_rng(0), noise=DepthNoise(dropout=0.0))
    assert np.isnan(hidden).all()  # the table top above the object's surface hides it


@pytest.mark.slow
def test_draft_revision_4_episodes_carry_256_compact_tracks_with_depth_readings():
    """As the capture: a point tracker's grid of tracks, each with a depth reading (NaN off the object),
    stored as float16 (the noise is far above its steps)."""
    from h2g_bench.data.io import Dataset
    from h2g_bench.geometry import transform_points
    from h2g_bench.sim.cameras import project
    from h2g_bench.synth.suites import ensure_suite

    ds = Dataset(ensure_suite("smoke", workers=1, progress=False, revision=4))
    for eid in ds.episode_ids("test"):
        ep = ds.load(eid)
        uv, d = ep.arrays["object_tracks_2d"], ep.arrays["object_tracks_depth"]
        assert uv.dtype == d.dtype == np.float16 and uv.shape[1] == d.shape[1] == 256
        ok = np.isfinite(d)
        # back-facing, hidden and occluded tracks have no reading; the share is the scene's, not a constant:
        # smoke's 5 draft-4 test episodes as an AVX2 machine generates them read 0.14, 0.44, 0.47, 0.57, 0.57
        assert 0.10 < ok.mean() < 0.95
        # at the first frame (the hand away) a reading is about the tracked point's true depth: off by the
        # sensor noise (~4 mm here), by the tracker's 2 px on slanted surfaces, and by the whole object
        # where the point is hidden but reported visible (~10 % of flags) — centimetres, not a table or a unit slip
        # (the median was 18 mm on the episode above with 14 % readings, generated on an AVX2 machine)
        ids = ep.arrays["object_track_ids"]
        _, z = project(transform_points(ep.truth["object_poses"][0], ep.arrays["object_points"][ids]),
                       ep.arrays["camera_K"], ep.arrays["camera_T_world_cam"])
        err = np.abs(d[0].astype(float) - z)[ok[0]]
        assert np.median(err) < 0.03 and np.percentile(err, 25) < 2 * float(DepthNoise().sigma_m(np.median(z)))
