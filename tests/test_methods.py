"""Method-level checks that need no training."""

import numpy as np

from h2g_bench.geometry import is_rotation
from h2g_bench.methods.retarget import MANO_TO_OPENPOSE, retarget_frame
from h2g_bench.registry import make_method
from h2g_bench.synth.hand import HandModel, open_pose


def test_retarget_frame_closes_along_thumb_to_index_and_sits_between_them():
    J = HandModel(0.19).joints(open_pose("pinch"))[MANO_TO_OPENPOSE]
    T, width = retarget_frame(J)
    assert is_rotation(T[:3, :3])
    thumb, index = J[4], J[8]
    axis = (index - thumb) / np.linalg.norm(index - thumb)
    assert abs(np.dot(T[:3, 0], axis)) > 0.9  # closing axis ≈ thumb → index
    assert np.linalg.norm(T[:3, 3] - 0.5 * (thumb + index)) < 0.03
    assert width == np.linalg.norm(thumb - index)


def test_retarget_plans_are_finite_proper_and_inside_the_demo(smoke):
    m = make_method("retarget")
    for eid in smoke.episode_ids("test"):
        demo = smoke.demo(eid)
        plan = m.plan(demo, rng=np.random.default_rng(0)).validate()
        assert np.all(np.isfinite(plan.poses)) and is_rotation(plan.poses[:, :3, :3])
        assert demo.hand_timestamps[0] <= plan.timestamps[0] < plan.timestamps[-1] <= demo.hand_timestamps[-1]


def test_antipodal_grasps_on_a_box_and_a_cylinder_are_force_closure_and_collision_free():
    import trimesh

    from h2g_bench.geometry import transform_points
    from h2g_bench.grasping import gripper_points, sample_antipodal
    from h2g_bench.sdf import GridSDF

    rng = np.random.default_rng(0)
    for mesh in (trimesh.creation.box([0.05, 0.04, 0.06]), trimesh.creation.cylinder(0.02, 0.07)):
        sdf = GridSDF(mesh)
        grasps = sample_antipodal(mesh, rng, sdf=sdf, n_points=150, n_approach=8)
        assert len(grasps) > 20
        cone = np.arctan(0.15)
        for g in grasps[::7]:
            axis = (g.contacts[1] - g.contacts[0]) / np.linalg.norm(g.contacts[1] - g.contacts[0])
            # two-contact force closure: the chord lies inside both friction cones
            assert np.arccos(np.clip(np.dot(-g.normals[0], axis), -1, 1)) <= cone + 1e-9
            assert np.arccos(np.clip(np.dot(g.normals[1], axis), -1, 1)) <= cone + 1e-9
            assert np.allclose(g.T_obj_tcp[:3, 0], axis)
            fingers, palm = gripper_points(g.width)
            assert sdf(transform_points(g.T_obj_tcp, fingers)).min() >= 0.001
            assert sdf(transform_points(g.T_obj_tcp, palm)).min() >= 0.004


def test_computed_plans_are_finite_proper_rotations_and_start_at_the_object(smoke):
    m = make_method("computed")
    for eid in smoke.episode_ids("test")[:3]:
        demo = smoke.demo(eid)
        plan = m.plan(demo, rng=np.random.default_rng(0)).validate()
        assert np.all(np.isfinite(plan.poses)) and is_rotation(plan.poses[:, :3, :3])
        start = demo.object_pose_start[:3, 3]
        assert np.linalg.norm(plan.grasp_pose[:3, 3] - start) < 0.12  # the grasp is on the object
        assert 0.0 <= plan.info["ik_reachable_share"] <= 1.0


def test_the_batched_finite_difference_gradient_follows_scipys_own_path_bit_for_bit(monkeypatch):
    """``computed`` refines orientations by L-BFGS-B with scipy's finite-difference gradient, every
    point of which it evaluates in one vectorised call (``workers=batched_map``). The optimiser must
    take exactly the steps it takes when scipy calls the objective point by point."""
    import h2g_bench.methods.computed as computed
    from h2g_bench.geometry import axis_angle_to_matrix, make_pose

    rng = np.random.default_rng(3)
    n = 23
    R0 = axis_angle_to_matrix(rng.normal(size=(n, 3)))
    pos = rng.normal(size=(n, 3)) * 0.1
    O_t = make_pose(axis_angle_to_matrix(rng.normal(size=(n, 3))), rng.normal(size=(n, 3)) * 0.1)
    args = (R0, pos, O_t, axis_angle_to_matrix(rng.normal(size=3)), rng.normal(size=3) * 0.05,
            computed.ComputedConfig())
    batched = computed.ComputedMethod._refine(*args)
    monkeypatch.setattr(computed, "batched_map", lambda batch_fn: lambda fun, points: list(map(fun, points)))
    one_by_one = computed.ComputedMethod._refine(*args)
    assert np.array_equal(batched, one_by_one)
    assert not np.array_equal(batched, R0)  # it did refine


def test_batched_map_gives_minimize_the_same_path_as_pointwise_calls():
    from scipy.optimize import minimize

    from h2g_bench.batched_map import batched_map

    c = np.random.default_rng(0).normal(size=7)

    def f_batch(X):  # each row by the same elementwise operations and last-axis sums as alone
        return np.sum(np.tanh(X * c) ** 2, axis=1) + np.sum((X[:, 1:] * X[:, :-1] - 0.3) ** 2, axis=1)

    def f(x):
        return float(f_batch(x[None])[0])

    plain = minimize(f, np.ones(7), method="L-BFGS-B")
    fast = minimize(f, np.ones(7), method="L-BFGS-B", options={"workers": batched_map(f_batch)})
    assert np.array_equal(plain.x, fast.x) and (plain.nit, plain.nfev) == (fast.nit, fast.nfev)
