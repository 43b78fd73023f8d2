"""MimicFunc and 3DFlowAction: the track lift, the function frame, the flow refinement, and plans
that depend on the observed tracks (so tracking failures hurt them, as the paper reports)."""

from __future__ import annotations

import numpy as np
import pytest

from h2g_bench.geometry import axis_angle_to_matrix, geodesic_angle, is_rotation, make_pose, transform_points
from h2g_bench.manipulation import manipulation_window
from h2g_bench.methods.common.tracking import track_object_poses
from h2g_bench.methods.flowaction3d import refine_with_flow, so3_exp
from h2g_bench.methods.mimicfunc import function_frame
from h2g_bench.registry import make_method
from h2g_bench.sim.cameras import project
from h2g_bench.sim.scene_constants import TABLE_TOP_Z


def _with_perfect_tracks(ep, poses, frames):
    """The episode's arrays with tracks (and, where the revision records them, depth readings) = exact
    projections of the tracked points under ``poses``."""
    X = ep.object_points[ep.object_track_ids]
    tr = np.array(ep.arrays["object_tracks_2d"], dtype=float)
    depth = ep.arrays.get("object_tracks_depth")
    depth = None if depth is None else np.array(depth, dtype=float)
    for f, T in zip(frames, poses):
        tr[f], z = project(transform_points(T, X), ep.camera_K, ep.camera_T_world_cam)
        if depth is not None:
            depth[f] = z
    ep.arrays["object_tracks_2d"] = tr
    if depth is not None:
        ep.arrays["object_tracks_depth"] = depth
    ep.arrays["track_visibility"] = np.ones_like(ep.arrays["track_visibility"])
    return ep


def test_the_track_lift_recovers_a_rotation_from_clean_tracks(smoke):
    ep = smoke.load(smoke.episode_ids("test")[0])
    O1 = ep.object_pose_start
    frames = np.arange(10)
    poses = np.stack([make_pose(axis_angle_to_matrix([0.0, 0.12 * i, 0.05 * i]) @ O1[:3, :3],
                                O1[:3, 3] + [0.0, 0.01 * i, 0.02 * i]) for i in frames])  # a 62° turn, lifted 18 cm
    est = track_object_poses(_with_perfect_tracks(ep, poses, frames), frames)
    assert np.degrees(geodesic_angle(est[:, :3, :3], poses[:, :3, :3])).max() < 3.0
    assert np.linalg.norm(est[:, :3, 3] - poses[:, :3, 3], axis=1).max() < 0.015  # depth: the weakest direction


def _fits_batched_and_pointwise_agree(demo, monkeypatch) -> None:
    import h2g_bench.methods.common.tracking as tracking

    frames = np.arange(0, 25)
    fast = [track_object_poses(demo, frames, use_depth=d) for d in (True, False)]
    with monkeypatch.context() as m:
        m.setattr(tracking, "batched_map", lambda batch_fn: lambda fun, points: list(map(fun, points)))
        slow = [track_object_poses(demo, frames, use_depth=d) for d in (True, False)]
    assert all(np.array_equal(a, b) for a, b in zip(fast, slow))
    assert not np.array_equal(fast[0][-1], fast[0][0])  # the object moved, the fit ran


def test_the_batched_jacobian_gives_the_pose_fit_its_pointwise_path_bit_for_bit(smoke, monkeypatch):
    """The pose fit evaluates its finite-difference points in one vectorised call; every lifted pose
    must be what scipy computes calling the residual point by point."""
    _fits_batched_and_pointwise_agree(smoke.demo(smoke.episode_ids("test")[0]), monkeypatch)


@pytest.mark.slow
def test_the_batched_jacobian_agrees_with_depth_readings_too(monkeypatch):
    from h2g_bench.data.io import Dataset
    from h2g_bench.synth.suites import ensure_suite

    ds = Dataset(ensure_suite("smoke", workers=1, progress=False, revision=4))
    demo = ds.demo(ds.episode_ids("test")[0])
    assert demo.object_tracks_depth is not None
    _fits_batched_and_pointwise_agree(demo, monkeypatch)


def test_a_long_steady_rotation_stays_a_proper_rotation(smoke):
    ep = smoke.load(smoke.episode_ids("test")[0])
    O1 = ep.object_pose_start
    frames = np.arange(min(len(ep.hand_timestamps), 48))
    poses = np.stack([make_pose(axis_angle_to_matrix([0.0, 0.0, 0.08 * i]) @ O1[:3, :3], O1[:3, 3]) for i in frames])
    est = track_object_poses(_with_perfect_tracks(ep, poses, frames), frames)
    assert all(is_rotation(T[:3, :3], tol=1e-9) for T in est)


def test_a_lost_track_keeps_the_previous_pose(smoke):
    ep = smoke.load(smoke.episode_ids("test")[0])
    ep.arrays["track_visibility"] = np.zeros_like(ep.arrays["track_visibility"])
    est = track_object_poses(ep, np.arange(5))
    assert np.allclose(est, ep.object_pose_start)


def test_function_frame_is_a_proper_frame_at_the_function_point():
    F = function_frame(np.array([0.1, 0, 0]), np.zeros(3), np.array([0.0, 0.05, 0.02]))
    assert is_rotation(F[:3, :3]) and np.allclose(F[:3, 3], [0.1, 0, 0]) and np.allclose(F[:3, 2], [1, 0, 0])
    assert np.allclose(F[:3, 0], np.array([0, 0.05, 0.02]) / np.hypot(0.05, 0.02))  # grasp direction ⟂ z
    F2 = function_frame(np.array([0.1, 0, 0]), np.zeros(3), np.array([0.2, 0, 0]))  # degenerate: still proper
    assert is_rotation(F2[:3, :3])


def test_so3_exp_matches_rodrigues():
    import torch

    w = np.array([[0.3, -0.2, 0.9], [1e-9, 0, 0]])
    R = so3_exp(torch.as_tensor(w)).numpy()
    assert np.allclose(R, axis_angle_to_matrix(w), atol=1e-7)


def test_flow_refinement_smooths_jitter_and_lifts_the_object_out_of_the_table():
    from h2g_bench.methods.flowaction3d import FlowAction3DConfig

    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 3)) * 0.02
    n = 12
    path = np.stack([make_pose(None, [0.5, 0.0, TABLE_TOP_Z + 0.05 + 0.01 * i]) for i in range(n)])
    noisy = path.copy()
    noisy[1:, :3, 3] += rng.normal(scale=0.01, size=(n - 1, 3))
    noisy[5, 2, 3] = TABLE_TOP_Z - 0.01  # one frame pushes the object into the table
    out = refine_with_flow(noisy, X, X, FlowAction3DConfig(refine_steps=400))
    assert np.allclose(out[0], noisy[0])  # the observed start stays
    jerk = lambda P: np.sum(np.diff(P[:, :3, 3], 2, axis=0) ** 2)  # noqa: E731
    assert jerk(out) < 0.5 * jerk(noisy)
    low = lambda P: transform_points(P[5], X)[:, 2].min()  # noqa: E731
    assert low(out) > low(noisy) + 0.01


@pytest.mark.parametrize("name", ["mimicfunc", "3dflowaction"])
def test_plans_are_proper_and_follow_the_observed_tracks(smoke, name):
    m = make_method(name)
    demo = smoke.demo(smoke.episode_ids("test")[1])
    p = m.plan(demo, rng=np.random.default_rng(0)).validate()
    assert np.all(np.isfinite(p.poses)) and is_rotation(p.poses[:, :3, :3])
    g0, g1 = manipulation_window(demo)
    assert len(p.poses) == g1 - g0 + 1
    # corrupt the tracks during the manipulation (a tracker that froze): the plan changes with them
    frozen = demo.arrays["object_tracks_2d"].copy()  # a Demo's arrays are read-only: build the edited one
    frozen[g0 + 1 :] = frozen[g0]
    demo.arrays["object_tracks_2d"] = frozen
    q = m.plan(demo, rng=np.random.default_rng(0)).validate()
    assert np.degrees(geodesic_angle(p.poses[-1, :3, :3], q.poses[-1, :3, :3])) > 5.0 or \
        np.linalg.norm(p.poses[-1, :3, 3] - q.poses[-1, :3, 3]) > 0.02
