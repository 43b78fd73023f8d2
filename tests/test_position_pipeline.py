"""The shared position optimisation (paper Eqs. 3–5): each step lowers its objective and keeps its
constraint on a constructed case."""

import numpy as np
import trimesh

import h2g_bench.methods.common.position as position
from h2g_bench.geometry import make_pose, random_rotation, transform_points
from h2g_bench.grasping import gripper_points
from h2g_bench.grippers import G1
from h2g_bench.methods.common.position import (
    contact_centres,
    contact_vertices,
    finalize_plan,
    grasp_objective,
    optimize_grasp_position,
    optimize_ik_feasibility,
    smooth_trajectory,
    smoothing_objective,
)
from h2g_bench.sdf import GridSDF
from h2g_bench.sim.kinematics import arm_kinematics

R_DOWN = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])


def test_grasp_optimisation_removes_penetration_and_lowers_its_objective():
    box = trimesh.creation.box([0.04, 0.05, 0.05])
    sdf = GridSDF(box)
    T_obj = make_pose(None, [0.45, 0.1, 0.725])
    # the fingers close along world y; start 1.5 cm off along y so one finger sits inside the box
    T = make_pose(R_DOWN, [0.45, 0.115, 0.735])
    contacts = transform_points(T_obj, np.array([[0, -0.025, 0.0], [0, 0.025, 0.0]]))
    res = optimize_grasp_position(T, contacts, sdf, T_obj, width=0.05)
    assert res.objective_after < 0.5 * res.objective_before
    fingers, palm = gripper_points(0.05, G1, open_margin=0.0)
    d = sdf(transform_points(np.linalg.inv(T_obj) @ res.pose, np.concatenate([fingers, palm])))
    assert d.min() > -0.002  # no penetration beyond the SDF grid resolution
    assert np.allclose(res.pose[:3, :3], T[:3, :3])  # orientation untouched


def test_grasp_objective_is_zero_penetration_term_when_clear():
    sdf = lambda p: np.ones(len(p))  # noqa: E731  (everything outside)
    pts = np.zeros((4, 3))
    T = make_pose(R_DOWN, [0, 0, 0])
    assert grasp_objective(np.zeros(3), T, np.zeros((0, 3)), sdf, pts) == 0.0


def test_smoothing_lowers_its_objective_and_keeps_the_endpoints():
    rng = np.random.default_rng(0)
    s = np.linspace(0, 1, 40)[:, None]
    x0 = np.hstack([s * 0.3, 0.05 * np.sin(4 * s), 0.1 * s]) + rng.normal(scale=0.004, size=(40, 3))
    a, b = x0[0] + 0.002, x0[-1] - 0.002
    x = smooth_trajectory(x0, a, b, lam_smooth=10, lam_ref=1)
    np.testing.assert_allclose(x[0], a)
    np.testing.assert_allclose(x[-1], b)
    x_init = x0.copy()
    x_init[0], x_init[-1] = a, b
    assert smoothing_objective(x, x0, 10, 1) < 0.5 * smoothing_objective(x_init, x0, 10, 1)
    assert np.abs(x - x0).max() < 0.02  # stays close to the reference curve


def test_ik_feasibility_moves_only_unreachable_frames_and_respects_limits():
    kin = arm_kinematics("left")
    reachable = [make_pose(R_DOWN, [0.45, 0.15, 0.80 + 0.01 * i]) for i in range(3)]
    far = make_pose(R_DOWN, [0.45, 0.15, 1.60])  # out of reach above the table
    poses = np.stack([*reachable, far])
    res = optimize_ik_feasibility(poses, "left")
    assert res.reachable[:3].all() and not res.moved[:3].any()
    np.testing.assert_allclose(res.poses[:3], poses[:3])
    assert res.moved[3] and res.reachable[3]
    assert res.poses[3][2, 3] < 1.6
    assert np.all(res.q >= kin.lower - 1e-9) and np.all(res.q <= kin.upper + 1e-9)


def test_a_stalled_ik_solve_ends_early_and_a_converging_one_is_untouched():
    kin = arm_kinematics("left")
    near = make_pose(R_DOWN, [0.45, 0.15, 0.82])
    full, early = kin.ik(near, restarts=0), kin.ik(near, restarts=0, stall_iters=10)
    assert full.success and np.array_equal(full.q, early.q) and full.iterations == early.iterations
    far = make_pose(R_DOWN, [0.45, 0.15, 1.60])
    full, early = kin.ik(far, restarts=0), kin.ik(far, restarts=0, stall_iters=10)
    assert not full.success and not early.success
    assert full.iterations == 150 and early.iterations < 50
    assert early.pos_err < full.pos_err * 1.1  # it stopped where the error had stopped falling


def test_the_pipeline_early_stop_reaches_every_ik_solve_of_a_plan(monkeypatch):
    """IK_STALL_ITERS is what every solve of finalize_plan (the arm choice's checks and Eq. 5's) runs
    with; the frames reachable without the early stop stay as they were."""
    poses = np.stack([*(make_pose(R_DOWN, [0.45, 0.15, 0.80 + 0.01 * i]) for i in range(4)),
                      make_pose(R_DOWN, [0.45, 0.15, 1.60])])
    seen = []
    solve = type(arm_kinematics("left")).ik

    def recording(self, *args, **kwargs):
        seen.append(kwargs.get("stall_iters", 0))
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(type(arm_kinematics("left")), "ik", recording)
    ts = np.linspace(0.0, 1.0, len(poses))
    monkeypatch.setattr(position, "IK_STALL_ITERS", 0)
    plain = finalize_plan(poses, ts, np.random.default_rng(0))
    assert seen and set(seen) == {0}
    seen.clear()
    monkeypatch.setattr(position, "IK_STALL_ITERS", 10)
    early = finalize_plan(poses, ts, np.random.default_rng(0))
    assert seen and set(seen) == {10}
    assert early.arm == plain.arm
    np.testing.assert_array_equal(early.poses[:4], plain.poses[:4])
    assert early.poses[4][2, 3] < 1.6  # the frame out of reach is still moved toward the arm


def test_contact_centre_follows_the_contact_vertices():
    # a hand whose points 10..14 sit 3 mm from the object (inside the 1 cm contact threshold) around
    # the point c; every other point is at least 5 cm away. The hand then moves rigidly, so the
    # contact centre of frame t is where the motion takes c: known without averaging any points.
    rng = np.random.default_rng(1)
    c = np.array([0.45, 0.10, 0.75])
    offsets = 0.004 * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 0]])  # centred on c
    far = c + rng.normal(size=(50, 3)) * 0.01
    far += 0.05 * (far - c) / np.linalg.norm(far - c, axis=1, keepdims=True)  # ≥ 5 cm from c
    hand0 = far.copy()
    hand0[10:15] = c + offsets
    obj = hand0[10:15] + np.array([0.0, 0.0, -0.003])  # the object's surface 3 mm below those points
    v = contact_vertices(hand0, obj)
    assert v.tolist() == [10, 11, 12, 13, 14]
    motions = [make_pose(random_rotation(rng), rng.normal(size=3) * 0.05) for _ in range(4)]
    hand = np.stack([hand0] + [transform_points(T, hand0) for T in motions])
    np.testing.assert_allclose(contact_centres(hand, v), np.stack([c] + [T[:3, :3] @ c + T[:3, 3] for T in motions]),
                               atol=1e-12)
