"""On-disk dataset format (DESIGN §4): atomic, deterministic writes and validated reads.

Layout of one dataset version::

    <root>/
      dataset.json            name, format_version, generator seed + parameters, counts, content hash
      manifest.csv            one row per episode: ids, split, category, group, viewpoint, similarity,
                              file path, content hash
      episodes/<id>.npz       arrays, ``truth/<name>`` arrays and ``__attrs__`` (JSON)
      objects/<object_id>/mesh.obj   (+ cached collision hulls under the CoACD cache)

Episode files are written as zip archives with fixed timestamps, so the same content gives the
same bytes and the dataset hash is reproducible. Every write goes to a temporary file in the same
folder and is renamed into place, so an interrupted run never leaves a half-written file.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import os
import tempfile
import zipfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from h2g_bench.data.hand_codec import decode_hand_points, encode_hand_points
from h2g_bench.data.ids import check_id, check_manifest_row, resolve_inside
from h2g_bench.data.schema import (
    FORMAT_VERSION,
    DatasetError,
    Demo,
    Episode,
    validate_episode,
)

MANIFEST_COLUMNS = (
    "episode_id", "object_id", "split", "category", "demonstrator", "demonstrator_id", "viewpoint",
    "grasp_type", "pair_similarity", "rotation_deg", "flagged", "file", "sha256",
)
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


# ----------------------------------------------------------------------------- atomic files
@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it into place only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | os.PathLike, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# ----------------------------------------------------------------------------- npz
def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A deterministic .npz (readable by ``np.load``): sorted members, fixed timestamps."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


# the stored form of hand_points where an episode carries hand_point_joint (data.hand_codec)
HAND_OFFSETS, HAND_OFFSET_STEP = "hand_point_offsets", "hand_point_offset_step"


def episode_to_arrays(ep: Episode, path: Any = "<memory>") -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = dict(ep.arrays)
    if "hand_point_joint" in out:
        points, kp, joint = out.pop("hand_points"), out["hand_keypoints"], out["hand_point_joint"]
        offsets, step = encode_hand_points(points, kp, joint)
        if not np.array_equal(decode_hand_points(offsets, kp, joint, step), np.asarray(points, np.float32)):
            raise DatasetError(path, "hand_points", "not on the grid its compact form stores (an episode with "
                                                    "hand_point_joint needs data.hand_codec.quantize_hand_points)")
        out[HAND_OFFSETS], out[HAND_OFFSET_STEP] = offsets, np.array([step])
    out.update({f"truth/{k}": v for k, v in ep.truth.items()})
    out["__attrs__"] = np.array(json.dumps(ep.attrs, sort_keys=True))
    out["__extra__"] = np.array(json.dumps(ep.extra, sort_keys=True))
    return out


def save_episode(ep: Episode, path: str | os.PathLike) -> str:
    """Validate, write atomically, return the file's sha256."""
    validate_episode(ep, path)
    data = npz_bytes(episode_to_arrays(ep, path))
    atomic_write_bytes(path, data)
    return hashlib.sha256(data).hexdigest()


def load_episode(path: str | os.PathLike, validate: bool = True, data: bytes | None = None) -> Episode:
    """Read (and validate) one episode file; ``data`` is its bytes when the caller already read them.

    Whatever is wrong with the file — truncated zip, corrupt deflate stream, a mangled ``.npy`` header,
    bad JSON, a schema violation — comes out as a :class:`DatasetError` naming the file (and the
    member or field where known), never as zlib's or numpy's own exception.
    """
    path = Path(path)
    if data is None and not path.exists():
        raise DatasetError(path, None, "episode file not found")
    raw: dict[str, np.ndarray] = {}
    member = None
    try:
        with np.load(io.BytesIO(data) if data is not None else path, allow_pickle=False) as z:
            for member in z.files:
                raw[member] = z[member]
    except Exception as e:  # zipfile, zlib, numpy's header parser and tokenizer all raise their own types
        raise DatasetError(path, member, f"not a readable .npz file (truncated or corrupt?): "
                                         f"{type(e).__name__}: {e}") from e
    if "__attrs__" not in raw:
        raise DatasetError(path, "__attrs__", "missing")
    try:
        attrs = json.loads(str(raw.pop("__attrs__").reshape(-1)[0]))
        extra = json.loads(str(raw.pop("__extra__", np.array(["{}"])).reshape(-1)[0]))
    except (json.JSONDecodeError, IndexError) as e:
        raise DatasetError(path, "__attrs__", f"invalid JSON: {e}") from e
    if not isinstance(attrs, dict) or not isinstance(extra, dict):
        raise DatasetError(path, "__attrs__", "must hold a JSON object")
    truth = {k[len("truth/"):]: v for k, v in raw.items() if k.startswith("truth/")}
    arrays = {k: v for k, v in raw.items() if not k.startswith("truth/")}
    if HAND_OFFSETS in arrays:
        _decode_hand(arrays, path)
    ep = Episode(arrays=arrays, truth=truth, attrs=attrs, extra=extra)
    if validate:
        validate_episode(ep, path)
    return ep


def _decode_hand(arrays: dict[str, np.ndarray], path: Path) -> None:
    """Replace the stored int8 offsets by ``hand_points`` (in place), naming what is missing or malformed."""
    for name in ("hand_keypoints", "hand_point_joint", HAND_OFFSET_STEP):
        if name not in arrays:
            raise DatasetError(path, name, f"missing (needed to decode {HAND_OFFSETS})")
    offsets, kp, joint = arrays.pop(HAND_OFFSETS), arrays["hand_keypoints"], arrays["hand_point_joint"]
    step = arrays.pop(HAND_OFFSET_STEP)
    if offsets.dtype != np.int8 or offsets.ndim != 3 or offsets.shape[2] != 3:
        raise DatasetError(path, HAND_OFFSETS, f"expected int8 of shape (N_h, M_h, 3), got {offsets.dtype} "
                                               f"{offsets.shape}")
    if step.shape != (1,) or step.dtype.kind != "f" or not 0 < float(step[0]) < 0.01:
        raise DatasetError(path, HAND_OFFSET_STEP, f"expected a step in metres in (0, 0.01), got {step!r}")
    if kp.ndim != 3 or kp.shape[0] != offsets.shape[0]:
        raise DatasetError(path, "hand_keypoints", f"expected (N_h, 21, 3) beside {HAND_OFFSETS} {offsets.shape}, "
                                                   f"got {kp.shape}")
    if joint.ndim != 1 or len(joint) != offsets.shape[1] or joint.dtype.kind not in "iu" \
            or np.any(joint < 0) or np.any(joint >= kp.shape[1]):
        raise DatasetError(path, "hand_point_joint", f"does not index hand_keypoints {kp.shape} for "
                                                     f"{HAND_OFFSETS} {offsets.shape}")
    arrays["hand_points"] = decode_hand_points(offsets, kp, joint, float(step[0]))


# ----------------------------------------------------------------------------- dataset
def write_manifest(path: str | os.PathLike, rows: list[dict[str, Any]]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=MANIFEST_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in sorted(rows, key=lambda r: r["episode_id"]):
        w.writerow({k: r.get(k, "") for k in MANIFEST_COLUMNS})
    atomic_write_text(path, buf.getvalue())


def dataset_hash(root: str | os.PathLike) -> str:
    """sha256 over the manifest and every object mesh (episode hashes are inside the manifest)."""
    root = Path(root)
    h = hashlib.sha256()
    h.update(b"manifest.csv\0" + sha256_file(root / "manifest.csv").encode())
    for mesh in sorted((root / "objects").glob("*/mesh.obj")):
        h.update(str(mesh.relative_to(root)).encode() + b"\0" + sha256_file(mesh).encode())
    return h.hexdigest()


def split_hash(entries: Iterable[tuple[str, str]]) -> str:
    """sha256 over sorted ``episode_id:episode_sha256`` lines: the identity of a set of episodes.

    Computable from a dataset's manifest and equally from run rows (which carry both fields), so a
    checkpoint records the split it was trained on, and a run's rows say which episodes they scored,
    independently of other splits (adding evaluation cases does not make a checkpoint stale). An
    episode file holds the object's sampled surface, so a changed mesh changes its hash too.
    """
    h = hashlib.sha256()
    for eid, sha in sorted(entries):
        h.update(f"{eid}:{sha}\n".encode())
    return h.hexdigest()


class Dataset:
    """A read-only view of one dataset folder with validated access to episodes and meshes."""

    def __init__(self, root: str | os.PathLike, verify_hashes: bool = False):
        self.root = Path(root)
        meta_path = self.root / "dataset.json"
        if not meta_path.exists():
            raise DatasetError(meta_path, None, "dataset.json not found (generate with `h2g-bench data generate`)")
        try:
            self.meta: dict[str, Any] = json.loads(meta_path.read_text())
        except json.JSONDecodeError as e:
            raise DatasetError(meta_path, None, f"invalid JSON: {e}") from e
        version = self.meta.get("format_version")
        if version != FORMAT_VERSION:
            raise DatasetError(
                meta_path, "format_version",
                f"dataset format {version!r} is not supported by this h2g-bench (expects {FORMAT_VERSION}); "
                "regenerate it with `h2g-bench data generate`",
            )
        manifest = self.root / "manifest.csv"
        if not manifest.exists():
            raise DatasetError(manifest, None, "manifest not found")
        with open(manifest, newline="") as f:
            reader = csv.DictReader(f)
            missing = set(MANIFEST_COLUMNS) - set(reader.fieldnames or [])
            if missing:
                raise DatasetError(manifest, sorted(missing)[0], "column missing from the manifest header")
            self.rows: dict[str, dict[str, str]] = {}
            for r in reader:  # ids are checked here, once: episode_path / mesh_path join them into paths
                check_manifest_row(r, path=manifest, line=reader.line_num)
                self.rows[r["episode_id"]] = r
        if verify_hashes:
            self.verify()

    # -- queries -------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return str(self.meta.get("name", self.root.name))

    @property
    def hash(self) -> str:
        return str(self.meta.get("content_hash", ""))

    def splits(self) -> list[str]:
        return sorted({r["split"] for r in self.rows.values()})

    def split_hash(self, split: str) -> str:
        """:func:`split_hash` of one split (all its episodes, flagged ones included). An eval pack
        (``synth.eval_packs``) holds only the evaluation splits and records the others' hashes."""
        if split not in self.splits() and split in self.meta.get("split_hashes", {}):
            return str(self.meta["split_hashes"][split])
        return split_hash((i, r["sha256"]) for i, r in self.rows.items() if r["split"] == split)

    def episode_ids(self, split: str | None = None, include_flagged: bool = True) -> list[str]:
        ids = [
            i for i, r in self.rows.items()
            if (split is None or r["split"] == split) and (include_flagged or r["flagged"] != "1")
        ]
        return sorted(ids)

    def episode_path(self, episode_id: str) -> Path:
        """The row's ``file`` (checked when the manifest was read), refused if it resolves outside
        the dataset (a symlink leading out of it)."""
        if episode_id not in self.rows:
            raise KeyError(f"episode '{episode_id}' is not in {self.root / 'manifest.csv'}")
        return resolve_inside(self.root, self.rows[episode_id]["file"], path=self.root / "manifest.csv", field="file")

    def load(self, episode_id: str, verify: bool = False) -> Episode:
        """One episode; with ``verify``, refused unless the file's bytes hash to its manifest row's sha256
        (what an evaluation scores must be the file the dataset's hash vouches for)."""
        path = self.episode_path(episode_id)
        if not verify:
            return load_episode(path)
        try:
            data = path.read_bytes()
        except OSError as e:
            raise DatasetError(path, None, f"episode file of '{episode_id}' cannot be read: {e}") from e
        actual, expected = hashlib.sha256(data).hexdigest(), self.rows[episode_id]["sha256"]
        if actual != expected:
            raise DatasetError(path, None, f"content hash {actual} differs from manifest.csv's {expected} "
                                           "(file changed or corrupt; regenerate or restore it)")
        return load_episode(path, data=data)

    def mesh_path(self, object_id: str) -> Path:
        """``objects/<object_id>/mesh.obj``; the id is checked here too, because callers pass ids read
        from episode files (``Episode.object_id``), not only from the manifest."""
        objects = self.root / "objects"
        check_id(object_id, what="object id", path=objects, field="object_id")
        return resolve_inside(self.root, f"objects/{object_id}/mesh.obj", path=objects, field="object_id")

    def mesh(self, object_id: str):
        from h2g_bench.data.meshes import load_mesh

        return load_mesh(self.mesh_path(object_id))

    def demo(self, episode_id: str) -> Demo:
        ep = self.load(episode_id)
        return ep.to_demo(self.mesh(ep.object_id))

    def verify(self) -> None:
        """Check every file against its manifest hash and the dataset hash."""
        for eid, r in self.rows.items():
            p = self.episode_path(eid)
            if not p.exists():
                raise DatasetError(p, None, f"episode file of '{eid}' is missing")
            if sha256_file(p) != r["sha256"]:
                raise DatasetError(p, None, "content hash differs from manifest.csv (file changed or corrupt)")
            obj = self.mesh_path(r["object_id"])
            if not obj.exists():
                raise DatasetError(obj, None, f"object mesh of '{eid}' is missing")
        if self.hash and dataset_hash(self.root) != self.hash:
            raise DatasetError(self.root / "dataset.json", "content_hash", "does not match the files on disk")
