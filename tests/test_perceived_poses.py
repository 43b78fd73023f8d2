"""Perceived, not given (issue 19 item 3): a Demo's object poses are a pose tracker's reports; the
simulator and the scores use the true ones (``truth/object_pose_*``), which no method receives."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from h2g_bench.data.io import Dataset, save_episode, write_manifest
from h2g_bench.geometry import axis_angle_to_matrix, geodesic_angle
from h2g_bench.registry import available_methods, get_method_class, is_privileged, make_method
from h2g_bench.runner import RunSpec, run
from h2g_bench.synth.observe import PoseTrackerNoise, observe_object_pose

EPISODE = "test-000-00"


def test_tracker_errors_follow_the_noise_model():
    """Per-axis spread in the camera frame as declared (depth larger), rotation about random axes,
    and the error grown by 1 + gain·occlusion."""
    rng = np.random.default_rng(0)
    noise = PoseTrackerNoise()
    T_wc = np.eye(4)
    T_wc[:3, :3] = axis_angle_to_matrix(np.array([np.pi, 0.0, 0.0]))  # looking down
    T = np.eye(4)
    T[:3, 3] = [0.4, 0.1, 0.75]

    def errors(occlusion: float) -> tuple[np.ndarray, np.ndarray]:
        out = [observe_object_pose(T, T_wc, occlusion, rng, noise) for _ in range(4000)]
        d_cam = np.stack([T_wc[:3, :3].T @ (o[:3, 3] - T[:3, 3]) for o in out]) * 1000
        ang = np.degrees([geodesic_angle(o[:3, :3], T[:3, :3]) for o in out])
        return d_cam, np.asarray(ang)

    d, ang = errors(0.0)
    np.testing.assert_allclose(d.std(axis=0), [noise.lateral_mm, noise.lateral_mm, noise.depth_mm], rtol=0.06)
    np.testing.assert_allclose(np.sqrt(np.mean(ang ** 2)), np.sqrt(3) * noise.rotation_deg, rtol=0.06)
    d_occ, ang_occ = errors(1.0)
    gain = 1 + noise.occlusion_gain
    np.testing.assert_allclose(d_occ.std(axis=0) / d.std(axis=0), gain, rtol=0.1)
    assert np.median(ang_occ) / np.median(ang) == pytest.approx(gain, rel=0.1)


def _tracked_copy(smoke: Dataset, root, shift: np.ndarray) -> Dataset:
    """``smoke`` with EPISODE's tracked poses replaced by the exact ones (under truth/*, as revision 4
    stores them) moved by ``shift``: a tracker's error the test knows."""
    shutil.copytree(smoke.root, root)
    ds = Dataset(root)
    ep = ds.load(EPISODE)
    for k in ("object_pose_start", "object_pose_end"):
        ep.truth[k] = ep.truth.get(k, ep.arrays[k]).copy()
        ep.arrays[k] = ep.truth[k].copy()
        ep.arrays[k][:3, 3] += shift
    rows = list(ds.rows.values())
    next(r for r in rows if r["episode_id"] == EPISODE)["sha256"] = save_episode(ep, ds.episode_path(EPISODE))
    write_manifest(root / "manifest.csv", rows)
    return Dataset(root)


def test_the_simulator_and_the_scores_use_the_true_poses_and_the_method_the_tracked_ones(smoke, tmp_path):
    from h2g_bench.envs.place import PlaceEnv

    shift = np.array([0.03, -0.02, 0.0])
    ds = _tracked_copy(smoke, tmp_path / "data", shift)
    ep = ds.load(EPISODE)
    demo = ep.to_demo()
    np.testing.assert_array_equal(demo.object_pose_end, ep.arrays["object_pose_end"])
    np.testing.assert_allclose(demo.object_pose_end[:3, 3] - ep.target_pose[:3, 3], shift, atol=1e-6)
    assert not hasattr(demo, "truth")

    env = PlaceEnv(dataset=ds, episodes=[EPISODE])
    _, info = env.reset(seed=0, options={"episode": EPISODE})
    np.testing.assert_allclose(env.sim.object_pose()[:3, 3], ep.start_pose[:3, 3], atol=2e-3)  # where it truly is
    np.testing.assert_array_equal(info["demo"].object_pose_start, ep.arrays["object_pose_start"])
    env.close()

    # the oracle replays the paired UMI, which held the object at its true poses: scored against the true
    # target it places as on the untouched data; scored against the tracked one it would miss by |shift|
    def oracle_row(data: Dataset, out) -> dict:
        spec = RunSpec(method="oracle", suite="smoke", split="test", seed=0, dataset_root=str(data.root))
        return run(spec, episodes=[EPISODE], out=out, executor="inline", progress=False)[1][0]

    before, after = oracle_row(smoke, tmp_path / "a"), oracle_row(ds, tmp_path / "b")
    assert before["success"] and after["success"]
    assert after["position_error_m"] == pytest.approx(before["position_error_m"], abs=2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in available_methods() if not is_privileged(get_method_class(n))])
def test_every_method_plans_from_a_demo_without_truth(smoke, name):
    """A method sees the Demo, never truth/*: with the episode's truth deleted (a recording has none)
    it plans exactly as from the full episode."""
    ep = smoke.load(EPISODE)
    mesh = smoke.mesh(ep.object_id)
    method = make_method(name)
    full = method.plan(ep.to_demo(mesh), rng=np.random.default_rng(0))
    ep.truth.clear()
    bare = method.plan(ep.to_demo(mesh), rng=np.random.default_rng(0))
    for field in ("poses", "timestamps", "closed", "grasp_pose"):
        np.testing.assert_array_equal(getattr(full, field), getattr(bare, field), err_msg=field)
    assert full.arm == bare.arm


@pytest.mark.slow
def test_revision_4_demos_carry_tracked_poses_and_its_truth_the_exact_ones():
    """Every revision-4 episode stores both; no Demo pose equals the true one, and the errors are a
    tracker's (millimetres and a few degrees, not centimetres)."""
    from h2g_bench.synth.suites import ensure_suite

    ds = Dataset(ensure_suite("smoke", workers=1, progress=False, revision=4))
    for eid in ds.episode_ids():
        ep = ds.load(eid)
        demo = ep.to_demo()
        for which, true in (("start", ep.start_pose), ("end", ep.target_pose)):
            seen = getattr(demo, f"object_pose_{which}")
            err_mm = 1000 * np.linalg.norm(seen[:3, 3] - true[:3, 3])
            err_deg = np.degrees(geodesic_angle(seen[:3, :3], true[:3, :3]))
            assert 0.05 < err_mm < 30 and 0.01 < err_deg < 15, (eid, which, err_mm, err_deg)
