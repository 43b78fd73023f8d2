import json
import zipfile

import numpy as np
import pytest
import trimesh
from conftest import make_episode

from h2g_bench.data.io import Dataset, dataset_hash, load_episode, save_episode, sha256_file, write_manifest
from h2g_bench.data.schema import FORMAT_VERSION, DatasetError, validate_episode


def _make_dataset(root, n=2):
    rows = []
    for i in range(n):
        ep = make_episode(f"ep-{i:03d}")
        sha = save_episode(ep, root / "episodes" / f"ep-{i:03d}.npz")
        rows.append({"episode_id": ep.id, "object_id": "obj-0", "split": "test", "category": "toys",
                     "demonstrator": "adult_male", "demonstrator_id": "D01", "viewpoint": "exo_topdown",
                     "grasp_type": "pinch", "pair_similarity": "0.95", "rotation_deg": "10", "flagged": "0",
                     "file": f"episodes/ep-{i:03d}.npz", "sha256": sha})
    (root / "objects" / "obj-0").mkdir(parents=True)
    trimesh.creation.box([0.05, 0.05, 0.05]).export(root / "objects" / "obj-0" / "mesh.obj")
    write_manifest(root / "manifest.csv", rows)
    (root / "dataset.json").write_text(json.dumps({"name": "t", "format_version": FORMAT_VERSION,
                                                   "content_hash": dataset_hash(root)}))
    return Dataset(root)


def test_round_trip_is_exact_and_deterministic(tmp_path):
    ep = make_episode()
    h1 = save_episode(ep, tmp_path / "a.npz")
    h2 = save_episode(ep, tmp_path / "b.npz")
    assert h1 == h2 == sha256_file(tmp_path / "a.npz")  # same content → same bytes
    back = load_episode(tmp_path / "a.npz")
    assert back.attrs == ep.attrs
    for k, v in ep.arrays.items():
        np.testing.assert_array_equal(back.arrays[k], v)
        assert back.arrays[k].dtype == v.dtype
    for k, v in ep.truth.items():
        np.testing.assert_array_equal(back.truth[k], v)


def test_demo_withholds_gripper_and_truth(tmp_path):
    ds = _make_dataset(tmp_path)
    demo = ds.demo("ep-000")
    assert "gripper_poses" not in demo.arrays and "grasp_index" not in demo.attrs
    with pytest.raises(AttributeError, match="withheld"):
        _ = demo.gripper_poses
    with pytest.raises(AttributeError):
        _ = demo.truth
    assert demo.mesh is not None and demo.hand_points.shape[1:] == (30, 3)


def test_missing_file_names_the_file(tmp_path):
    with pytest.raises(DatasetError, match="nope.npz"):
        load_episode(tmp_path / "nope.npz")


@pytest.mark.parametrize("field,value,msg", [
    ("hand_keypoints", np.zeros((12, 20, 3)), "expected shape"),
    ("object_pose_end", np.full((4, 4), np.nan), "non-finite"),
    ("contact_map_start", np.zeros(41), "disagrees"),
])
def test_bad_field_is_named(tmp_path, field, value, msg):
    ep = make_episode()
    ep.arrays[field] = value
    with pytest.raises(DatasetError, match=msg) as e:
        save_episode(ep, tmp_path / "x.npz")
    assert field in str(e.value) and "x.npz" in str(e.value)
    assert not (tmp_path / "x.npz").exists()  # nothing half-written


def test_nan_on_disk_is_caught_on_load(tmp_path):
    ep = make_episode()
    save_episode(ep, tmp_path / "x.npz")
    with np.load(tmp_path / "x.npz") as z:
        raw = {k: z[k] for k in z.files}
    raw["hand_keypoints"] = raw["hand_keypoints"].copy()
    raw["hand_keypoints"][0, 0, 0] = np.nan
    np.savez(tmp_path / "y.npz", **raw)
    with pytest.raises(DatasetError, match=r"y\.npz.*hand_keypoints.*non-finite"):
        load_episode(tmp_path / "y.npz")


def test_truncated_npz(tmp_path):
    save_episode(make_episode(), tmp_path / "x.npz")
    data = (tmp_path / "x.npz").read_bytes()
    (tmp_path / "x.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        load_episode(tmp_path / "x.npz")


def test_missing_mesh_and_changed_file_are_reported(tmp_path):
    ds = _make_dataset(tmp_path)
    ds.verify()
    (tmp_path / "objects" / "obj-0" / "mesh.obj").unlink()
    with pytest.raises(DatasetError, match="mesh"):
        ds.verify()
    with pytest.raises(Exception, match="mesh.obj"):
        ds.demo("ep-000")


def test_wrong_dataset_version(tmp_path):
    _make_dataset(tmp_path)
    meta = json.loads((tmp_path / "dataset.json").read_text())
    meta["format_version"] = FORMAT_VERSION + 1
    (tmp_path / "dataset.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match="format_version"):
        Dataset(tmp_path)


def test_index_fields_are_checked():
    ep = make_episode()
    ep.attrs["release_index"] = 0
    with pytest.raises(DatasetError, match="release_index"):
        validate_episode(ep)


def test_npz_is_a_plain_zip(tmp_path):
    save_episode(make_episode(), tmp_path / "x.npz")
    with zipfile.ZipFile(tmp_path / "x.npz") as z:
        assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in z.infolist())
