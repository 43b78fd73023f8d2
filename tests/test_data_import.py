"""`h2g-bench data import`: recordings in the documented layout → a dataset the whole suite reads."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from h2g_bench.cli import main
from h2g_bench.data.io import Dataset
from h2g_bench.data.schema import DatasetError
from h2g_bench.synth.importer import import_recordings, read_recording, write_recording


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
        for k in ("hand_timestamps", "hand_keypoints", "gripper_poses", "gripper_width", "camera_K",
                  "camera_T_world_cam"):
            np.testing.assert_allclose(got.arrays[k], orig.arrays[k], atol=1e-6, err_msg=k)
        # a recording's object poses are the measured ones, which the import takes as the truth
        np.testing.assert_allclose(got.target_pose, orig.target_pose, atol=1e-6)
        np.testing.assert_allclose(got.start_pose, orig.start_pose, atol=1e-6)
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
        _check_pair_similarity(got, orig, derived=i == 0)
        cm = got.arrays["contact_map_start"]
        assert cm.max() > 0.5 and cm.min() >= 0.0  # the hand touches the object at the grasp frame
        # test-split episodes passed the oracle replay when generated; imported, they pass it again,
        # and the manifest's flag is that replay's verdict
        replay = got.extra["oracle_replay"]
        assert replay["valid"] and replay["success"], (eid, replay)
        assert ds.rows[eid]["flagged"] == "0"
    assert ds.meta["counts"]["flagged"] == 0
    # the suite runs on it: the oracle executes an imported episode
    assert main(["run", "--method", "oracle", "--dataset", str(out), "--split", "test", "--limit", "1", "--workers", "1",
                 "--out", str(tmp_path / "runs"), "--quiet"]) == 0


def _check_pair_similarity(got, orig, derived: bool) -> None:
    """The imported pair similarity is the paper's TS between the UMI path and the hand contact
    centre over the episode's own windows, and close to what the generator measured on the same
    motion. The generator uses a fixed point of the true hand, the importer the centroid of the
    observed contact region, so they differ: on the smoke suite by 0.022 and 0.024 (revision 3), by
    0.061 and 0.066 (revision 4), by 0.093 and 0.019 (revision 5) with the annotated windows and object
    poses, and by 0.163 (revision 3), 0.042 (revision 4) and 0.167 (revision 5) where both are derived."""
    from h2g_bench.metrics import trajectory_similarity

    a, b = got.attrs["grasp_index"], got.attrs["release_index"]
    g0, g1 = got.attrs["hand_grasp_index"], got.attrs["hand_release_index"]
    ts = trajectory_similarity(got.arrays["gripper_poses"][a : b + 1, :3, 3], got.truth["hand_contact_centre"][g0 : g1 + 1])
    assert got.attrs["pair_similarity"] == pytest.approx(ts, abs=1e-12)
    tol = 0.2 if derived else 0.1
    assert abs(got.attrs["pair_similarity"] - orig.attrs["pair_similarity"]) < tol, (got.id, tol)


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


def _tree(root) -> dict[str, bytes]:
    """Every file below ``root`` with its bytes: equal before and after means nothing was written."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("bad", ["../x", "../../x", "<absolute>", "a/b", ".hidden", ""])
def test_an_object_id_that_names_another_folder_is_refused_before_anything_is_written(recordings, tmp_path, capsys,
                                                                                       bad):
    src, ids = recordings
    bad = str(tmp_path / "abs") if bad == "<absolute>" else bad
    meta_path = src / "episodes" / ids[1] / "meta.json"
    meta = json.loads(meta_path.read_text())
    planted = src / "objects" / bad  # ("objects" / an absolute id is the absolute path)
    if not planted.exists():  # a real object where the id points: an unchecked importer reads it, then writes there
        shutil.copytree(src / "objects" / meta["object_id"], planted)
    meta_path.write_text(json.dumps({**meta, "object_id": bad}))
    out = tmp_path / "out"
    before = _tree(tmp_path)  # --out's parent, the recording (and the planted object) included
    with pytest.raises(DatasetError) as e:
        import_recordings(src, out, progress=False, validate_physics=False)
    assert repr(bad) in str(e.value) and "meta.json [field 'object_id']" in str(e.value), str(e.value)
    assert main(["data", "import", str(src), "--out", str(out), "--quiet", "--no-physics"]) == 2
    assert repr(bad) in capsys.readouterr().err
    assert _tree(tmp_path) == before and not out.exists() and not list(tmp_path.glob(".out.importing*"))


def test_an_episode_folder_whose_name_is_not_an_id_is_refused(recordings, tmp_path):
    src, ids = recordings
    (src / "episodes" / ids[1]).rename(src / "episodes" / "take 2")
    with pytest.raises(DatasetError, match="episode folder name 'take 2' is not a valid id"):
        import_recordings(src, tmp_path / "out", progress=False, validate_physics=False)
    assert not (tmp_path / "out").exists()
