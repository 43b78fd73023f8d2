"""`h2g-bench data import`: recordings in the documented layout → a dataset the whole suite reads."""

from __future__ import annotations

import json

import numpy as np
import pytest

from h2g_bench.cli import main
from h2g_bench.data.importer import import_recordings, read_recording, write_recording
from h2g_bench.data.io import Dataset
from h2g_bench.data.schema import DatasetError


@pytest.fixture()
def recordings(smoke, tmp_path):
    """Three smoke episodes (two objects) written as recordings; the first without the optional files."""
    ids = smoke.episode_ids("test")[:3]
    src = tmp_path / "rec"
    for i, eid in enumerate(ids):
        ep = smoke.load(eid)
        write_recording(ep, smoke.mesh_path(ep.object_id), src, "test", with_indices=i > 0, with_object_poses=i > 0,
                        with_tracks=i > 0)
    return src, ids


def test_import_round_trips_what_was_recorded_and_derives_the_rest(smoke, recordings, tmp_path):
    src, ids = recordings
    out = import_recordings(src, tmp_path / "ds", progress=False)
    ds = Dataset(out, verify_hashes=True)
    assert ds.episode_ids("test") == ids and ds.meta["counts"]["episodes"] == 3
    for i, eid in enumerate(ids):
        orig, got = smoke.load(eid), ds.load(eid)
        for k in ("hand_timestamps", "hand_keypoints", "gripper_poses", "gripper_width", "object_pose_end",
                  "camera_K", "camera_T_world_cam"):
            np.testing.assert_allclose(got.arrays[k], orig.arrays[k], atol=1e-6, err_msg=k)
        np.testing.assert_allclose(got.arrays["hand_points"], orig.arrays["hand_points"].astype(np.float32), atol=1e-3)
        if i > 0:  # given in meta.json
            for k in ("hand_grasp_index", "hand_release_index", "grasp_index", "release_index", "grasp_type",
                      "hand_scale"):
                assert got.attrs[k] == orig.attrs[k], k
        else:  # derived: the hand's contact window (contact starts while the fingers close, a few frames
            # before the annotated grasp) and the gripper's closed window
            assert abs(got.attrs["hand_grasp_index"] - orig.attrs["hand_grasp_index"]) <= 4
            assert abs(got.attrs["hand_release_index"] - orig.attrs["hand_release_index"]) <= 4
            assert (got.attrs["grasp_index"], got.attrs["release_index"]) == (orig.attrs["grasp_index"],
                                                                            orig.attrs["release_index"])
            assert abs(got.attrs["hand_scale"] / orig.attrs["hand_scale"] - 1) < 0.2  # from the keypoints' bones
            assert got.attrs["grasp_type"] == "unknown"
        assert 0.0 <= got.attrs["pair_similarity"] <= 1.0
        cm = got.arrays["contact_map_start"]
        assert cm.max() > 0.5 and cm.min() >= 0.0  # the hand touches the object at the grasp frame
    rows = {r["episode_id"]: r for r in ds.rows.values()}
    assert all(r["flagged"] in ("0", "1") for r in rows.values())
    # the suite runs on it: the oracle executes an imported episode
    assert main(["run", "--method", "oracle", "--dataset", str(out), "--split", "test", "--limit", "1", "--workers", "1",
                 "--out", str(tmp_path / "runs"), "--quiet"]) == 0


@pytest.mark.parametrize("breakage,file,field", [
    (lambda d: (d / "umi.npz").unlink(), "umi.npz", None),
    (lambda d: np.savez(d / "hand.npz", timestamps=np.arange(5.0), vertices=np.zeros((5, 10, 3)),
                        keypoints=np.zeros((5, 20, 3))), "hand.npz", "keypoints"),
    (lambda d: (d / "meta.json").write_text(json.dumps({**json.loads((d / "meta.json").read_text()),
                                                        "viewpoint": "drone"})), "meta.json", "viewpoint"),
    (lambda d: (d / "camera.json").write_text("{not json"), "camera.json", None),
    (lambda d: np.savez(d / "object.npz", pose_start=np.eye(4) * 2, pose_end=np.eye(4)), "object.npz", "pose_start"),
])
def test_bad_input_names_the_file_and_field_and_writes_nothing(recordings, tmp_path, capsys, breakage, file, field):
    src, ids = recordings
    breakage(src / "episodes" / ids[1])
    with pytest.raises(DatasetError) as e:
        read_recording(src, ids[1])
    assert file in str(e.value) and (field is None or f"'{field}'" in str(e.value)), str(e.value)
    out = tmp_path / "ds"
    assert main(["data", "import", str(src), "--out", str(out), "--quiet", "--no-physics"]) == 2
    assert file in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".ds.importing*"))


def test_an_existing_dataset_is_not_replaced_without_overwrite(recordings, tmp_path):
    src, _ = recordings
    out = tmp_path / "ds"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="already exists"):
        import_recordings(src, out, progress=False, validate_physics=False)
    assert (out / "keep.txt").read_text() == "mine"
