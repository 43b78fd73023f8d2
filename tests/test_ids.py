"""Ids from manifests are checked before they become paths: a manifest row with ``../x`` or ``/abs``
as an episode id, object id or file is refused when the dataset is opened, naming file and field;
paths that resolve outside the dataset (through a symlink) are refused where they are built.
(The importer's side, recordings with such ids, is in test_data_import.py.)"""

from __future__ import annotations

import csv

import pytest
from test_data_io import _make_dataset

from h2g_bench.data.ids import check_id, check_relative, resolve_inside
from h2g_bench.data.io import Dataset
from h2g_bench.data.schema import DatasetError

BAD_IDS = ["../x", "..", "/abs", "a/b", "a\\b", "", ".hidden", "-x", "x..y", "x y", "\u00e9t\u00e9", None, 3]


@pytest.mark.parametrize("value", ["test-000-00", "train-0001", "obj_1.v2", "A"])
def test_plain_ids_pass_unchanged(value):
    assert check_id(value, what="episode id", path="m.csv", field="episode_id") == value


@pytest.mark.parametrize("value", BAD_IDS)
def test_an_id_that_could_name_another_folder_is_refused_naming_it(value):
    with pytest.raises(DatasetError) as e:
        check_id(value, what="object id", path="ds/manifest.csv", field="object_id")
    assert str(e.value).startswith(f"ds/manifest.csv [field 'object_id']: object id {value!r} is not a valid id")
    assert (e.value.path, e.value.field) == ("ds/manifest.csv", "object_id")


@pytest.mark.parametrize("value,ok", [("episodes/a.npz", True), ("a.npz", True), ("episodes/../../x.npz", False),
                                      ("/etc/passwd", False), ("episodes\\a.npz", False), ("episodes//a.npz", True),
                                      ("", False)])
def test_a_relative_file_is_a_path_of_ids(value, ok):
    if ok:
        assert check_relative(value, what="file", path="m.csv", field="file") == value
    else:
        with pytest.raises(DatasetError, match="file"):
            check_relative(value, what="file", path="m.csv", field="file")


def test_resolve_inside_follows_symlinks(tmp_path):
    (tmp_path / "root").mkdir()
    (tmp_path / "outside").mkdir()
    (tmp_path / "root" / "link").symlink_to(tmp_path / "outside")
    assert resolve_inside(tmp_path / "root", "not/yet/there", path="p", field="f") == tmp_path / "root/not/yet/there"
    with pytest.raises(DatasetError, match="outside"):
        resolve_inside(tmp_path / "root", "link/mesh.obj", path="p", field="f")
    with pytest.raises(DatasetError, match="outside"):
        resolve_inside(tmp_path / "root", "../outside", path="p", field="f")


def _rewrite_manifest(root, field: str, value: str) -> None:
    """Set ``field`` of the manifest's second row to ``value`` (the first stays valid)."""
    path = root / "manifest.csv"
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    rows[1][field] = value
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


@pytest.mark.parametrize("field", ["episode_id", "object_id", "file"])
@pytest.mark.parametrize("value", ["../x", "/abs"])
def test_a_manifest_row_with_such_an_id_is_refused_when_the_dataset_is_opened(tmp_path, field, value):
    _make_dataset(tmp_path)
    _rewrite_manifest(tmp_path, field, value)
    with pytest.raises(DatasetError) as e:
        Dataset(tmp_path)
    assert e.value.path == str(tmp_path / "manifest.csv") and e.value.field == field
    assert repr(value) in str(e.value) and "line 3" in str(e.value), str(e.value)


def test_mesh_and_episode_paths_stay_inside_the_dataset(tmp_path):
    ds = _make_dataset(tmp_path / "ds")
    assert ds.mesh_path("obj-0") == tmp_path / "ds" / "objects" / "obj-0" / "mesh.obj"
    for bad in ("../x", "/abs"):  # ids also come from episode files (Episode.object_id), not only the manifest
        with pytest.raises(DatasetError, match="object id"):
            ds.mesh_path(bad)
    # a dataset folder whose episodes/ is a symlink out of it
    (tmp_path / "ds" / "episodes").rename(tmp_path / "elsewhere")
    (tmp_path / "ds" / "episodes").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(DatasetError, match="outside"):
        ds.episode_path("ep-000")
