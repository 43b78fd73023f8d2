"""The observed hand's compact stored form (data.hand_codec): exact round trips, honest errors, smaller files."""

from dataclasses import replace

import numpy as np
import pytest

from h2g_bench.data.hand_codec import (
    GRID_STEP_M,
    decode_hand_points,
    encode_hand_points,
    offset_step,
    quantize_hand_points,
)
from h2g_bench.data.io import HAND_OFFSETS, load_episode, npz_bytes, save_episode
from h2g_bench.data.schema import DatasetError
from h2g_bench.synth.generator import Demonstrator, GeneratorConfig, ObjectAsset, Rejected, derive_seed, generate_episode
from h2g_bench.synth.objects import make_object


def _episode_pair():
    """One take generated twice from the same seed: hand stored as float16 points, and compactly."""
    rng = np.random.default_rng(11)
    fam, mesh = make_object("decor", rng)
    obj = ObjectAsset.build("obj", "decor", fam, mesh, 11)
    plain = GeneratorConfig()
    for attempt in range(10):
        try:
            seed = derive_seed(1, attempt)
            demo = Demonstrator("D01", "adult_male", 0.205)
            return (generate_episode(obj, demo, "exo_topdown", "e", seed, plain),
                    generate_episode(obj, demo, "exo_topdown", "e", seed, replace(plain, compact_hand=True)))
        except Rejected:
            continue
    pytest.skip("no episode in 10 attempts for this object")


@pytest.fixture(scope="module")
def pair():
    return _episode_pair()


def test_the_compact_hand_is_the_observed_hand_on_a_sub_millimetre_grid(pair):
    plain, compact = pair
    assert compact.arrays["hand_points"].dtype == np.float32
    assert compact.arrays["hand_point_joint"].dtype == np.int8
    # float16 is within half its spacing of the estimate, the grid within half its step (≤ 0.75 mm for
    # an adult hand), so the two stored forms differ by at most the sum
    f16 = plain.arrays["hand_points"]
    _offsets, step = encode_hand_points(compact.arrays["hand_points"], compact.arrays["hand_keypoints"],
                                        compact.arrays["hand_point_joint"])
    assert step <= 0.75e-3
    err = np.abs(compact.arrays["hand_points"] - f16.astype(np.float32))
    assert np.all(err <= np.spacing(np.abs(f16)).astype(np.float32) / 2 + step / 2 + 1e-6)
    # nothing else the capture reports moves, beyond the contact maps read from the same hand
    for name in ("hand_keypoints", "object_tracks_2d", "gripper_poses", "object_pose_end"):
        np.testing.assert_array_equal(compact.arrays[name], plain.arrays[name])
    np.testing.assert_allclose(compact.arrays["contact_map_end"], plain.arrays["contact_map_end"], atol=0.05)


def test_saving_and_loading_give_back_the_same_hand_bit_for_bit_in_a_smaller_file(pair, tmp_path):
    plain, compact = pair
    save_episode(compact, tmp_path / "c.npz")
    save_episode(plain, tmp_path / "p.npz")
    back = load_episode(tmp_path / "c.npz")
    np.testing.assert_array_equal(back.arrays["hand_points"], compact.arrays["hand_points"])
    np.testing.assert_array_equal(back.arrays["hand_point_joint"], compact.arrays["hand_point_joint"])
    assert HAND_OFFSETS not in back.arrays
    demo = back.to_demo()
    assert demo.hand_points.shape == plain.arrays["hand_points"].shape
    # re-saving what was loaded writes the same bytes: the codec is idempotent
    assert (tmp_path / "c.npz").read_bytes() == _saved_bytes(back, tmp_path / "again.npz")
    with np.load(tmp_path / "c.npz") as z:
        assert z[HAND_OFFSETS].dtype == np.int8
    assert (tmp_path / "c.npz").stat().st_size < 0.7 * (tmp_path / "p.npz").stat().st_size


def _saved_bytes(ep, path):
    save_episode(ep, path)
    return path.read_bytes()


def test_hand_points_off_the_grid_are_refused_at_save_naming_the_field(pair, tmp_path):
    _plain, compact = pair
    arrays = dict(compact.arrays)
    arrays["hand_points"] = arrays["hand_points"] + np.float32(1e-4)  # an edit that skipped quantize_hand_points
    bad = replace(compact, arrays=arrays)
    with pytest.raises(DatasetError, match=r"hand_points.*quantize_hand_points"):
        save_episode(bad, tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()


@pytest.mark.parametrize("drop,field", [("hand_point_joint", "hand_point_joint"),
                                        ("hand_point_offset_step", "hand_point_offset_step")])
def test_a_compact_file_missing_what_decodes_it_names_the_field(pair, tmp_path, drop, field):
    _plain, compact = pair
    save_episode(compact, tmp_path / "c.npz")
    with np.load(tmp_path / "c.npz") as z:
        members = {k: z[k] for k in z.files if k != drop}
    (tmp_path / "broken.npz").write_bytes(npz_bytes(members))
    with pytest.raises(DatasetError, match=field):
        load_episode(tmp_path / "broken.npz")


def test_a_joint_index_outside_the_skeleton_is_a_dataset_error(pair, tmp_path):
    _plain, compact = pair
    save_episode(compact, tmp_path / "c.npz")
    with np.load(tmp_path / "c.npz") as z:
        members = {k: z[k] for k in z.files}
    members["hand_point_joint"] = members["hand_point_joint"].copy()
    members["hand_point_joint"][0] = 40
    (tmp_path / "broken.npz").write_bytes(npz_bytes(members))
    with pytest.raises(DatasetError, match="hand_point_joint"):
        load_episode(tmp_path / "broken.npz")


def test_a_larger_hand_gets_a_coarser_step_never_clipped_offsets():
    rng = np.random.default_rng(0)
    kp = rng.normal(size=(4, 21, 3)).astype(np.float32)
    joint = rng.integers(0, 21, 50).astype(np.int8)
    for reach in (0.02, 0.06, 0.09):
        pts = kp[:, joint] + rng.uniform(-reach, reach, (4, 50, 3)).astype(np.float32)
        offsets, step = encode_hand_points(pts, kp, joint)
        assert step == pytest.approx(GRID_STEP_M * max(1, np.ceil(np.abs(pts - kp[:, joint]).max() / (127 * GRID_STEP_M))))
        back = decode_hand_points(offsets, kp, joint, step)
        assert np.abs(back - pts).max() <= step / 2 + 1e-6
        q = quantize_hand_points(back, kp, joint)
        np.testing.assert_array_equal(q, back)
        assert offset_step(back - kp[:, joint]) == step


def test_keypoints_that_cannot_decode_the_hand_are_a_dataset_error(pair, tmp_path):
    _plain, compact = pair
    save_episode(compact, tmp_path / "c.npz")
    with np.load(tmp_path / "c.npz") as z:
        members = {k: z[k] for k in z.files}
    members["hand_keypoints"] = members["hand_keypoints"][:-1]  # one frame short of the offsets
    (tmp_path / "broken.npz").write_bytes(npz_bytes(members))
    with pytest.raises(DatasetError, match="hand_keypoints"):
        load_episode(tmp_path / "broken.npz")


def test_points_just_past_a_step_boundary_are_quantised_to_a_grid_that_saving_keeps():
    """Found by generating draft 4's mini: the largest offset just above 3 × 127 grid steps takes the
    1 mm step, and rounded to it the largest offset (95 steps) fits the 0.75 mm step, which saving then
    chose, so the episode's points were no longer on the grid it stored."""
    rng = np.random.default_rng(1)
    kp = rng.normal(size=(2, 21, 3)).astype(np.float32)
    joint = rng.integers(0, 21, 40).astype(np.int8)
    d = rng.uniform(-0.02, 0.02, (2, 40, 3)).astype(np.float32)
    d[0, 0, 0] = 127 * 3 * GRID_STEP_M * 1.001
    pts = kp[:, joint] + d
    assert offset_step(pts - kp[:, joint]) == pytest.approx(4 * GRID_STEP_M)
    q = quantize_hand_points(pts, kp, joint)
    offsets, step = encode_hand_points(q, kp, joint)
    np.testing.assert_array_equal(decode_hand_points(offsets, kp, joint, step), q)  # saving keeps it, bit for bit
    np.testing.assert_array_equal(quantize_hand_points(q, kp, joint), q)
    assert np.abs(q - pts).max() <= 4 * GRID_STEP_M  # at most half a step per round, two rounds here
