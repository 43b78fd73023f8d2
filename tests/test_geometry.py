import numpy as np
import pytest

from h2g_bench import geometry as G


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def test_quaternion_and_axis_angle_round_trips(rng):
    R = G.random_rotation(rng, 200)
    assert G.is_rotation(R)
    np.testing.assert_allclose(G.quat_to_matrix(G.matrix_to_quat(R)), R, atol=1e-10)
    np.testing.assert_allclose(G.axis_angle_to_matrix(G.matrix_to_axis_angle(R)), R, atol=1e-8)
    np.testing.assert_allclose(G.rot6d_to_matrix(G.matrix_to_rot6d(R)), R, atol=1e-10)
    q = G.matrix_to_quat(R)
    assert np.all(q[:, 0] >= 0) and np.allclose(np.linalg.norm(q, axis=1), 1)


def test_axis_angle_near_pi_and_zero():
    for angle in (0.0, 1e-9, np.pi - 1e-7, np.pi):
        v = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]) * angle
        R = G.axis_angle_to_matrix(v)
        np.testing.assert_allclose(G.axis_angle_to_matrix(G.matrix_to_axis_angle(R)), R, atol=1e-7)
        assert G.geodesic_angle(np.eye(3), R) == pytest.approx(angle, abs=1e-7)


def test_pose_compose_invert_and_slerp(rng):
    T = G.make_pose(G.random_rotation(rng), rng.normal(size=3))
    np.testing.assert_allclose(G.compose(T, G.invert_pose(T)), np.eye(4), atol=1e-12)
    Ra, Rb = G.random_rotation(rng), G.random_rotation(rng)
    mid = G.slerp(Ra, Rb, 0.5)
    total = G.geodesic_angle(Ra, Rb)
    assert G.geodesic_angle(Ra, mid) == pytest.approx(total / 2, abs=1e-9)
    np.testing.assert_allclose(G.slerp(Ra, Rb, 1.0), Rb, atol=1e-9)
    Ti = G.interpolate_pose(G.make_pose(Ra, [0, 0, 0]), G.make_pose(Rb, [1, 2, 3]), 0.25)
    np.testing.assert_allclose(Ti[:3, 3], [0.25, 0.5, 0.75])


def test_grasp_angle_is_symmetric_under_flip_about_approach(rng):
    R = G.random_rotation(rng)
    assert G.grasp_angle(R, R @ G.FLIP_Z) == pytest.approx(0.0, abs=1e-7)
    assert G.geodesic_angle(R, R @ G.FLIP_Z) == pytest.approx(np.pi, abs=1e-7)
    turn = G.axis_angle_to_matrix(np.array([0.0, 0.0, np.radians(30)]))
    assert np.degrees(G.grasp_angle(R, R @ turn)) == pytest.approx(30.0, abs=1e-6)


def test_kabsch_recovers_transform_under_noise_and_never_reflects(rng):
    src = rng.normal(size=(100, 3))
    T = G.make_pose(G.random_rotation(rng), rng.normal(size=3))
    dst = G.transform_points(T, src) + rng.normal(scale=1e-3, size=src.shape)
    est = G.kabsch(src, dst)
    assert np.degrees(G.geodesic_angle(est[:3, :3], T[:3, :3])) < 0.1
    assert np.linalg.norm(est[:3, 3] - T[:3, 3]) < 1e-3
    # a mirrored point set must still give a proper rotation (the reflection fix)
    mirrored = src * np.array([1, 1, -1])
    assert np.linalg.det(G.kabsch(src, mirrored)[:3, :3]) == pytest.approx(1.0)


def test_three_keypoint_round_trip_and_orientation_code(rng):
    T = G.make_pose(G.random_rotation(rng, 20), rng.normal(size=(20, 3)))
    k = G.tcp_to_keypoints(T)
    for robust in (True, False):
        np.testing.assert_allclose(G.keypoints_to_tcp(k, robust=robust), T, atol=1e-9)
    # the TCP is the midpoint of l and r, c lies behind it along the approach axis
    np.testing.assert_allclose(0.5 * (k[:, 1] + k[:, 2]), T[:, :3, 3], atol=1e-12)
    R = G.orientation_to_rotation(G.keypoints_orientation(k))
    np.testing.assert_allclose(R, T[:, :3, :3], atol=1e-9)
    noisy = k + rng.normal(scale=0.003, size=k.shape)
    Tn = G.keypoints_to_tcp(noisy)
    assert np.allclose(np.linalg.det(Tn[:, :3, :3]), 1.0)
    assert np.degrees(G.geodesic_angle(Tn[:, :3, :3], T[:, :3, :3])).max() < 10


def test_the_vectorised_shepperd_branches_equal_the_per_matrix_ones_bit_for_bit(rng):
    """matrix_to_quat switches from a per-matrix loop to vectorised branches above a batch size;
    both must give the same bits (every generated episode and committed row depends on them),
    including the branch boundaries: 180° turns about each axis, the identity, degenerate input."""
    v = G.normalize(rng.normal(size=(3000, 3)))
    R = np.concatenate([
        G.axis_angle_to_matrix(rng.normal(size=(3000, 3)) * 2.0),
        G.axis_angle_to_matrix(v * (np.pi - rng.uniform(0, 1e-6, (3000, 1)))),  # w ≈ 0: the three other branches
        G.axis_angle_to_matrix(v * rng.uniform(0, 1e-7, (3000, 1))),
        np.stack([np.eye(3), np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1]), np.zeros((3, 3)),
                  np.full((3, 3), np.nan)]),
        rng.normal(size=(500, 3, 3)),  # not rotations: every comparison of the rule is exercised
    ])
    tr = np.trace(R, axis1=1, axis2=2)
    assert np.array_equal(G._shepperd_rows(R, tr), G._shepperd_vector(R, tr), equal_nan=True)
    small, large = R[: G._SHEPPERD_VECTOR_FROM - 1], R[: 4 * G._SHEPPERD_VECTOR_FROM]
    assert np.array_equal(G.matrix_to_quat(large)[: len(small)], G.matrix_to_quat(small))
    assert np.array_equal(G.matrix_to_quat(large[3]), G.matrix_to_quat(large)[3])
