import numpy as np
import pytest

from h2g_bench import metrics as M
from h2g_bench.geometry import FLIP_Z, axis_angle_to_matrix, random_rotation

TAU = M.TS_FRACTION * M.TABLE_WIDTH


def _traj(n=60):
    s = np.linspace(0, 1, n)
    return np.stack([0.4 + 0.2 * s, 0.1 * np.sin(3 * s), 0.8 + 0.1 * s * (1 - s)], 1)


def test_ts_identical_is_one():
    a = _traj()
    assert M.trajectory_similarity(a, a) == pytest.approx(1.0)


def test_ts_constant_offset_half_tau_is_half():
    a = _traj()
    b = a + np.array([0.0, 0.0, TAU / 2])
    assert M.trajectory_similarity(a, b) == pytest.approx(0.5, abs=1e-9)


def test_ts_offset_beyond_tau_is_zero():
    a = _traj()
    # perpendicular to the path (along it, DTW would legitimately re-align the two)
    assert M.trajectory_similarity(a, a + [0, 0, TAU]) == pytest.approx(0.0, abs=1e-12)
    assert M.trajectory_similarity(a, a + [0, 0, 3 * TAU]) == 0.0


def test_ts_is_time_warp_invariant():
    a = _traj(60)
    s = np.linspace(0, 1, 90) ** 1.7  # same path, different timing
    b = np.stack([0.4 + 0.2 * s, 0.1 * np.sin(3 * s), 0.8 + 0.1 * s * (1 - s)], 1)
    assert M.trajectory_similarity(a, b) > 0.98


def test_goa_symmetry_and_known_angle():
    R = random_rotation(np.random.default_rng(1))
    assert M.goa_deg(R, R @ FLIP_Z) == pytest.approx(0.0, abs=1e-6)
    tilt = axis_angle_to_matrix(np.array([np.radians(25), 0, 0]))
    assert M.goa_deg(R @ tilt, R) == pytest.approx(25.0, abs=1e-6)


def test_topa_known_rotation_and_sr_threshold():
    R = random_rotation(np.random.default_rng(2))
    turn = axis_angle_to_matrix(np.array([0, 0, np.radians(40)]))
    assert M.topa_deg(R @ turn, R) == pytest.approx(40.0, abs=1e-6)
    assert M.success([0.5, 0, 0.7], [0.5 + 0.069, 0, 0.7])
    assert not M.success([0.5, 0, 0.7], [0.5 + 0.071, 0, 0.7])


def test_wilson_interval_edges_and_known_value():
    e = M.wilson_interval(0, 10)
    assert e.value == 0 and e.low == 0 and 0.25 < e.high < 0.35
    e = M.wilson_interval(10, 10)
    assert e.high == pytest.approx(1.0) and 0.65 < e.low < 0.75
    e = M.wilson_interval(156, 186)  # the paper's 83.87 %
    assert e.low == pytest.approx(0.7795, abs=2e-3) and e.high == pytest.approx(0.8854, abs=2e-3)


def test_bootstrap_mean_is_seeded_and_brackets_the_mean():
    x = np.random.default_rng(3).normal(10, 2, 100)
    a, b = M.bootstrap_mean(x), M.bootstrap_mean(x)
    assert a == b
    assert a.low < x.mean() < a.high
    assert (a.high - a.low) == pytest.approx(2 * 1.96 * 2 / 10, rel=0.25)


def test_dtw_rejects_bad_input():
    with pytest.raises(ValueError):
        M.dtw_distance(np.zeros((0, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError):
        M.dtw_distance(np.full((5, 3), np.nan), np.zeros((5, 3)))
