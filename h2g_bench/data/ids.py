"""Ids and relative paths read from manifests and recordings, checked before they name a file.

An episode id, an object id or a manifest's ``file`` column becomes part of a path
(``objects/<object_id>/mesh.obj``, ``episodes/<episode_id>.npz``). Unchecked, an id such as ``../x``
or ``/abs`` reads or writes outside the dataset (``Path("a") / "/abs"`` is ``/abs``), so every id is
held to one rule — :data:`ID_PATTERN`, no ``..`` — and every path built from one is resolved and must
stay inside its folder (which also refuses a symlink that leads out of it). A violation is a
:class:`~h2g_bench.data.schema.DatasetError` that names the file, the field and the bad value.
"""

from __future__ import annotations

import os
import re
from pathlib import Path, PurePosixPath
from typing import Any

from h2g_bench.data.schema import DatasetError

ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
ID_RULE = "letters, digits, '.', '_' and '-', starting with a letter or digit, no '..'"


def check_id(value: Any, *, what: str, path: Any, field: str | None) -> str:
    """``value`` if it is a valid id, else a :class:`DatasetError` naming ``path``, ``field`` and it.

    ``what`` says what the id is ("object id", "episode id") so the message reads on its own.
    """
    if not isinstance(value, str) or not ID_PATTERN.fullmatch(value) or ".." in value:
        raise DatasetError(path, field, f"{what} {value!r} is not a valid id ({ID_RULE})")
    return value


def check_relative(value: Any, *, what: str, path: Any, field: str | None) -> str:
    """``value`` if it is a relative POSIX path whose every part is a valid id (a manifest's ``file``
    column, e.g. ``episodes/test-000-00.npz``), else a :class:`DatasetError` naming it."""
    if not isinstance(value, str) or not value or "\\" in value or value.startswith("/"):
        raise DatasetError(path, field, f"{what} {value!r} is not a relative path inside the dataset")
    for part in PurePosixPath(value).parts:
        check_id(part, what=f"{what} {value!r}: part", path=path, field=field)
    return value


def resolve_inside(root: str | os.PathLike, relative: str | os.PathLike, *, path: Any, field: str | None) -> Path:
    """``root / relative``, refused unless it resolves (symlinks followed) to a path inside ``root``.

    Returned unresolved (as the caller spelled it), so messages and stored paths keep their form.
    Neither needs to exist: the importer resolves where it is about to write.
    """
    root = Path(root)
    target = root / relative
    if not target.resolve().is_relative_to(root.resolve()):
        raise DatasetError(path, field, f"{os.fspath(relative)!r} resolves to {target.resolve()}, outside {root}")
    return target


def check_manifest_row(row: dict[str, Any], *, path: Any, line: int) -> None:
    """The ids and the file of one manifest row (``line`` of ``path``, header = line 1): what
    :class:`~h2g_bench.data.io.Dataset` later joins into paths, checked when the manifest is read."""
    where = f"line {line} of the manifest: "
    check_id(row.get("episode_id"), what=f"{where}episode id", path=path, field="episode_id")
    check_id(row.get("object_id"), what=f"{where}object id", path=path, field="object_id")
    check_relative(row.get("file"), what=f"{where}file", path=path, field="file")
