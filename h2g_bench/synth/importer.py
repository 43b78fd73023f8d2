"""``h2g-bench data import``: real paired recordings → a dataset in the suite's episode format.

A recording folder (all lengths in metres, all poses 4×4 world ← local, world = the robot's table
frame of DESIGN §3)::

    <source>/
      objects/<object_id>/mesh.obj          # or .ply / .stl / .off / .glb; the object frame
      objects/<object_id>/object.json       # {"category": "toys", "family": "figurine"}  (family optional)
      episodes/<episode_id>/meta.json       # see META_REQUIRED / META_OPTIONAL below
      episodes/<episode_id>/hand.npz        # timestamps (N_h,), vertices (N_h, M_h, 3): the estimated hand
                                            #   surface (MANO's 778 vertices), keypoints (N_h, 21, 3) in MANO
                                            #   joint order; optional valid (N_h,) bool
      episodes/<episode_id>/object.npz      # pose_start, pose_end; optional poses (N_h, 4, 4) from an object tracker
      episodes/<episode_id>/umi.npz         # timestamps (N_g,), poses (N_g, 4, 4) TCP, width (N_g,)
      episodes/<episode_id>/camera.json     # {"K": 3×3, "T_world_cam": 4×4, "image_size": [w, h]}
      episodes/<episode_id>/tracks.npz      # optional, from a point tracker: points_object (K, 3) the tracked
                                            #   points in the object frame, tracks_2d (N_h, K, 2) pixels,
                                            #   visibility (N_h, K) bool

What the importer derives, with the suite's own code: the object point sample and normals (seeded
per object), contact maps (the appendix formula) at the grasp and release frames, the hand contact
centre, wrist frames from the keypoints, grasp / release frames (hand: contact with the object;
UMI: the gripper's closing and opening) where ``meta.json`` does not give them, the pair similarity
(the paper's TS between the UMI path and the hand contact centre), and — when ``tracks.npz`` is
absent — 2-D tracks from the object poses through the suite's tracker model (documented in
:mod:`h2g_bench.synth.observe`). A real recording has no noise-free hand, so ``truth/hand_keypoints``
is the estimate itself, and ``truth/object_poses`` is ``object.npz:poses`` when given, else the
object motion induced by the hand (Kabsch of the contact region, the paper's Computed prior).
Every episode is then replayed by the oracle on the simulated robot: failures are kept but flagged,
exactly as generated training episodes are.

Bad input raises :class:`~h2g_bench.data.schema.DatasetError` naming the file and the field, before
anything is written — an episode folder name or ``object_id`` that is not a plain id
(:func:`h2g_bench.data.ids.check_id`: no ``..``, no separators, not absolute) included, since both
name folders that are read and written. The dataset is assembled in a temporary folder beside
``out`` and moved into place only when complete, so an interrupted or failed import leaves nothing
half-written.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from h2g_bench.data.ids import check_id, resolve_inside
from h2g_bench.data.io import atomic_write_json, dataset_hash, save_episode, write_manifest
from h2g_bench.data.schema import (
    CATEGORIES,
    DEMONSTRATOR_GROUPS,
    FORMAT_VERSION,
    HAND_SIDES,
    VIEWPOINTS,
    DatasetError,
    Episode,
    validate_episode,
)
from h2g_bench.geometry import geodesic_angle, is_pose, make_pose, normalize, transform_points

META_REQUIRED = {"object_id": str, "split": str, "demonstrator": str, "demonstrator_id": str, "viewpoint": str,
                 "hand_side": str}
META_OPTIONAL = {"grasp_type": str, "hand_scale": float, "hand_grasp_index": int, "hand_release_index": int,
                 "grasp_index": int, "release_index": int}
SPLITS = ("train", "val", "test", "hand-scale", "viewpoint")
MESH_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb")
REFERENCE_HAND_LENGTH = 0.19  # m: hand_scale = hand length / this (the schema's convention)
N_OBJECT_POINTS = 1024
N_TRACKS = 48


# ----------------------------------------------------------------------------- reading, with named errors
def _json(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise DatasetError(path, None, "file missing")
    try:
        obj = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(path, None, f"invalid JSON: {e}") from e
    if not isinstance(obj, dict):
        raise DatasetError(path, None, "expected a JSON object")
    return obj


def _npz(path: Path, required: dict[str, tuple], optional: dict[str, tuple] | None = None) -> dict[str, np.ndarray]:
    """Arrays of an .npz with their shapes checked; a shape entry of None is a free dimension."""
    if not path.exists():
        raise DatasetError(path, None, "file missing")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise DatasetError(path, None, f"cannot be read as .npz ({e})") from e
    out = {}
    for name, shape in {**required, **(optional or {})}.items():
        if name not in data:
            if name in required:
                raise DatasetError(path, name, "missing")
            continue
        a = data[name]
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            raise DatasetError(path, name, f"expected shape {tuple('*' if s is None else s for s in shape)}, got {a.shape}")
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            raise DatasetError(path, name, "non-finite values")
        out[name] = a
    return out


def _matrix(path: Path, obj: dict[str, Any], name: str, shape: tuple[int, ...]) -> np.ndarray:
    if name not in obj:
        raise DatasetError(path, name, "missing")
    try:
        a = np.asarray(obj[name], dtype=float)
    except (TypeError, ValueError) as e:
        raise DatasetError(path, name, f"not a numeric array ({e})") from e
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise DatasetError(path, name, f"expected a finite {shape} array, got shape {a.shape}")
    return a


def _check_poses(path: Path, name: str, T: np.ndarray) -> None:
    if not np.all([is_pose(t, tol=1e-4) for t in T.reshape(-1, 4, 4)]):
        raise DatasetError(path, name, "not a rigid transform (rotation block not orthonormal, or last row not 0 0 0 1)")


# ----------------------------------------------------------------------------- derived quantities
def wrist_frames(kp: np.ndarray) -> np.ndarray:
    """Wrist poses (N, 4, 4) from MANO-order keypoints: origin at the wrist, x toward the middle
    MCP, z the palm normal (wrist, index MCP, ring MCP)."""
    out = np.empty((len(kp), 4, 4))
    for i, k in enumerate(kp):
        x = normalize(k[4] - k[0])
        z = normalize(np.cross(k[1] - k[0], k[10] - k[0]))
        z = normalize(z - np.dot(z, x) * x)
        out[i] = make_pose(np.stack([x, np.cross(z, x), z], axis=1), k[0])
    return out


def _umi_window(width: np.ndarray) -> tuple[int, int]:
    """First and last frame with the gripper closed (width below the midpoint of its range)."""
    thr = 0.5 * (width.min() + width.max())
    closed = np.flatnonzero(width < thr - 1e-9)
    if len(closed) < 2:
        raise ValueError("the gripper never closes")
    return int(closed[0]), int(closed[-1])


def _read_object(src: Path, object_id: str, cache: dict[str, Any]) -> dict[str, Any]:
    if object_id in cache:
        return cache[object_id]
    from h2g_bench.data.meshes import MeshError, load_mesh

    folder = resolve_inside(src / "objects", object_id, path=src / "objects", field="object_id")
    meshes = [p for p in sorted(folder.glob("mesh.*")) if p.suffix.lower() in MESH_SUFFIXES] if folder.exists() else []
    if not meshes:
        raise DatasetError(folder / "mesh.obj", None, f"no mesh for object '{object_id}' ({'/'.join(MESH_SUFFIXES)})")
    try:
        mesh = load_mesh(meshes[0])
    except MeshError as e:
        raise DatasetError(meshes[0], None, str(e)) from e
    meta_path = folder / "object.json"
    meta = _json(meta_path)
    if meta.get("category") not in CATEGORIES:
        raise DatasetError(meta_path, "category", f"{meta.get('category')!r} not in {CATEGORIES}")
    from h2g_bench.seeding import derive_seed
    from h2g_bench.synth.generator import sample_surface

    pts, normals = sample_surface(mesh, N_OBJECT_POINTS, np.random.default_rng(derive_seed("import", object_id)))
    cache[object_id] = {"mesh": mesh, "mesh_path": meshes[0], "category": meta["category"],
                        "family": str(meta.get("family", "")), "points": pts, "normals": normals}
    return cache[object_id]


def read_recording(src: str | Path, episode_id: str, objects: dict[str, Any] | None = None) -> Episode:
    """One recorded episode → an :class:`Episode` (validated against the schema)."""
    from h2g_bench.metrics import trajectory_similarity
    from h2g_bench.synth.observe import contact_map

    folder, meta_path, meta = _read_meta(Path(src), episode_id)
    obj = _read_object(Path(src), meta["object_id"], {} if objects is None else objects)
    rec = _read_streams(folder)
    hand, objp, umi = rec["hand"], rec["object"], rec["umi"]
    H, kp = hand["vertices"].astype(float), hand["keypoints"].astype(float)
    n_h = len(H)
    O1, ON = objp["pose_start"].astype(float), objp["pose_end"].astype(float)
    pts = obj["points"]
    g0, g1, a, b = _windows(meta, meta_path, folder / "umi.npz", H, pts, O1, ON, umi["width"].astype(float))
    O_t, centre = _object_motion(folder / "hand.npz", objp, H, pts, g0, g1)
    ids, tracks, vis = _tracks(folder, obj, O_t, H, rec["K"], rec["T_wc"], episode_id, n_h)

    # hand length ≈ the wrist → middle fingertip bone chain (unchanged by finger curl), median over frames
    chain = (0, 4, 5, 6, 18)  # wrist, middle MCP, PIP, DIP, tip
    hand_length = float(np.median(sum(np.linalg.norm(kp[:, j] - kp[:, i], axis=1) for i, j in zip(chain, chain[1:]))))
    arrays = {
        "object_points": pts.astype(np.float32), "object_normals": obj["normals"].astype(np.float32),
        "object_pose_start": O1, "object_pose_end": ON,
        "hand_timestamps": hand["timestamps"].astype(float), "hand_points": H.astype(np.float16),
        "hand_keypoints": kp.astype(np.float32),
        "hand_valid": hand["valid"].astype(bool) if "valid" in hand else np.ones(n_h, dtype=bool),
        "camera_K": rec["K"], "camera_T_world_cam": rec["T_wc"], "camera_image_size": rec["size"],
        "object_track_ids": ids, "object_tracks_2d": tracks.astype(np.float32), "track_visibility": vis,
        "contact_map_start": contact_map(transform_points(O1, pts), H[g0]).astype(np.float32),
        "contact_map_end": contact_map(transform_points(ON, pts), H[g1]).astype(np.float32),
        "gripper_timestamps": umi["timestamps"].astype(float), "gripper_poses": umi["poses"].astype(float),
        "gripper_width": umi["width"].astype(float),
    }
    truth = {"hand_keypoints": kp.astype(np.float32), "wrist_poses": wrist_frames(kp),
             "hand_contact_centre": centre, "object_poses": O_t}
    sim = trajectory_similarity(umi["poses"][a : b + 1, :3, 3], centre[g0 : g1 + 1])
    attrs = {
        "episode_id": episode_id, "object_id": meta["object_id"], "category": obj["category"],
        "hand_side": meta["hand_side"], "demonstrator": meta["demonstrator"], "demonstrator_id": meta["demonstrator_id"],
        "hand_scale": float(meta.get("hand_scale", hand_length / REFERENCE_HAND_LENGTH)),
        "viewpoint": meta["viewpoint"], "hand_grasp_index": g0, "hand_release_index": g1,
        "grasp_index": a, "release_index": b, "grasp_type": str(meta.get("grasp_type", "unknown")),
        "pair_similarity": float(sim),
    }
    rot = float(np.degrees(geodesic_angle(O1[:3, :3], ON[:3, :3])))
    ep = Episode(arrays=arrays, truth=truth, attrs=attrs,
                 extra={"imported_from": str(folder), "rotation_deg": rot, "family": obj["family"], "motion": "recorded"})
    validate_episode(ep, folder)
    return ep


def _read_meta(src: Path, episode_id: str) -> tuple[Path, Path, dict[str, Any]]:
    """(the episode's folder, its meta.json, the checked metadata)."""
    check_id(episode_id, what="episode folder name", path=src / "episodes", field=None)
    folder = resolve_inside(src / "episodes", episode_id, path=src / "episodes", field=None)
    meta_path = folder / "meta.json"
    meta = _json(meta_path)
    for name, typ in META_REQUIRED.items():
        if not isinstance(meta.get(name), typ):
            raise DatasetError(meta_path, name, f"missing or not a {typ.__name__}")
    # the object id names folders where the recording is read and the dataset written
    check_id(meta["object_id"], what="object id", path=meta_path, field="object_id")
    for name, typ in META_OPTIONAL.items():
        if name in meta and not (isinstance(meta[name], typ) or (typ is float and isinstance(meta[name], int))):
            raise DatasetError(meta_path, name, f"expected {typ.__name__}")
    for name, allowed in (("split", SPLITS), ("demonstrator", DEMONSTRATOR_GROUPS), ("viewpoint", VIEWPOINTS),
                          ("hand_side", HAND_SIDES)):
        if meta[name] not in allowed:
            raise DatasetError(meta_path, name, f"{meta[name]!r} not in {allowed}")
    return folder, meta_path, meta


def _read_streams(folder: Path) -> dict[str, Any]:
    """hand.npz, object.npz, umi.npz and camera.json, each checked for shapes, lengths and proper poses."""
    hp = folder / "hand.npz"
    hand = _npz(hp, {"timestamps": (None,), "vertices": (None, None, 3), "keypoints": (None, 21, 3)}, {"valid": (None,)})
    n_h = len(hand["timestamps"])
    for name in ("vertices", "keypoints", "valid"):
        if name in hand and len(hand[name]) != n_h:
            raise DatasetError(hp, name, f"{len(hand[name])} frames, but timestamps has {n_h}")
    if n_h < 3 or np.any(np.diff(hand["timestamps"]) <= 0):
        raise DatasetError(hp, "timestamps", "needs at least 3 strictly increasing time stamps")
    op = folder / "object.npz"
    objp = _npz(op, {"pose_start": (4, 4), "pose_end": (4, 4)}, {"poses": (n_h, 4, 4)})
    for name, T in objp.items():
        _check_poses(op, name, T)
    up = folder / "umi.npz"
    umi = _npz(up, {"timestamps": (None,), "poses": (None, 4, 4), "width": (None,)})
    n_g = len(umi["timestamps"])
    for name in ("poses", "width"):
        if len(umi[name]) != n_g:
            raise DatasetError(up, name, f"{len(umi[name])} frames, but timestamps has {n_g}")
    _check_poses(up, "poses", umi["poses"])
    cp = folder / "camera.json"
    cam = _json(cp)
    K, T_wc = _matrix(cp, cam, "K", (3, 3)), _matrix(cp, cam, "T_world_cam", (4, 4))
    size = _matrix(cp, cam, "image_size", (2,)).astype(np.int32)
    _check_poses(cp, "T_world_cam", T_wc)
    return {"hand": hand, "object": objp, "umi": umi, "K": K, "T_wc": T_wc, "size": size}


def _windows(meta: dict[str, Any], meta_path: Path, umi_path: Path, H: np.ndarray, pts: np.ndarray, O1: np.ndarray,
             ON: np.ndarray, width: np.ndarray) -> tuple[int, int, int, int]:
    """(hand grasp, hand release, UMI grasp, UMI release) frames: as annotated, else detected (the hand's
    from contact, the UMI's from its opening)."""
    from h2g_bench.manipulation import detect_grasp_window

    if "hand_grasp_index" in meta and "hand_release_index" in meta:
        g0, g1 = int(meta["hand_grasp_index"]), int(meta["hand_release_index"])
    else:
        g0, g1 = detect_grasp_window(H, pts, O1, ON)
    if not 0 <= g0 < g1 < len(H):
        raise DatasetError(meta_path, "hand_grasp_index", f"grasp/release frames ({g0}, {g1}) not inside [0, {len(H)})")
    if "grasp_index" in meta and "release_index" in meta:
        return g0, g1, int(meta["grasp_index"]), int(meta["release_index"])
    try:
        a, b = _umi_window(width)
    except ValueError as e:
        raise DatasetError(umi_path, "width", str(e)) from e
    return g0, g1, a, b


def _object_motion(hand_path: Path, objp: dict[str, np.ndarray], H: np.ndarray, pts: np.ndarray, g0: int,
                   g1: int) -> tuple[np.ndarray, np.ndarray]:
    """(object pose per hand frame: recorded, else carried by the hand's contact region; the hand's
    contact centre per frame)."""
    from h2g_bench.manipulation import induced_object_poses
    from h2g_bench.synth.observe import hand_contact_centre

    n_h = len(H)
    O1, ON = objp["pose_start"].astype(float), objp["pose_end"].astype(float)
    W1 = transform_points(O1, pts)
    d = np.linalg.norm(H[g0][:, None] - W1[None, ::4], axis=2).min(1)
    region = np.flatnonzero(d < 0.04)
    if "poses" in objp:
        O_t = objp["poses"].astype(float)
    else:
        if len(region) < 3:
            raise DatasetError(hand_path, "vertices", f"the hand does not touch the object at the grasp frame {g0}")
        O_t = np.concatenate([np.repeat(O1[None], g0, 0), induced_object_poses(H, O1, g0, g1, region),
                              np.repeat(ON[None], n_h - g1 - 1, 0)])
        O_t[g1:] = ON
    centre = []
    for i in range(n_h):
        c = hand_contact_centre(H[i], transform_points(O_t[i], pts))
        centre.append(c if c is not None else (centre[-1] if centre else H[i].mean(0)))
    return O_t, np.asarray(centre)


def _tracks(folder: Path, obj: dict[str, Any], O_t: np.ndarray, H: np.ndarray, K: np.ndarray, T_wc: np.ndarray,
            episode_id: str, n_h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(track point ids, 2-D tracks, visibility): the recording's tracks.npz, else simulated ones."""
    from h2g_bench.seeding import derive_seed
    from h2g_bench.synth.observe import track_points

    pts = obj["points"]
    tk = folder / "tracks.npz"
    rng = np.random.default_rng(derive_seed("import", episode_id))
    if tk.exists():
        tr = _npz(tk, {"points_object": (None, 3), "tracks_2d": (n_h, None, 2), "visibility": (n_h, None)})
        from scipy.spatial import cKDTree

        _, ids = cKDTree(pts).query(tr["points_object"].astype(float))
        return ids.astype(np.int32), tr["tracks_2d"].astype(float), tr["visibility"].astype(bool)
    ids = np.sort(rng.choice(len(pts), N_TRACKS, replace=False)).astype(np.int32)
    tracks, vis = track_points(pts, obj["normals"], ids, O_t, H, K, T_wc, rng)
    return ids, tracks, vis


# ----------------------------------------------------------------------------- the whole import
def import_recordings(src: str | Path, out: str | Path, *, name: str | None = None, validate_physics: bool = True,
                      progress: bool = True, overwrite: bool = False) -> Path:
    """Import every episode under ``src/episodes`` into a new dataset folder ``out``."""
    from tqdm import tqdm

    from h2g_bench.data.meshes import obj_bytes
    from h2g_bench.synth.suites import make_replay_env, oracle_replay

    src, out = Path(src), Path(out)
    ep_root = src / "episodes"
    # hidden folders (.git, .ipynb_checkpoints) are not episodes; every other name must be a valid id
    ids = sorted(p.name for p in ep_root.iterdir() if p.is_dir() and not p.name.startswith(".")) if ep_root.is_dir() else []
    if not ids:
        raise DatasetError(ep_root, None, "no episode folders (see `h2g-bench data import --help` for the layout)")
    if out.exists() and not overwrite:
        raise DatasetError(out, None, "already exists (pass --overwrite to replace it)")
    objects: dict[str, Any] = {}
    episodes = [read_recording(src, e, objects) for e in ids]  # every error surfaces before anything is written

    tmp = out.parent / f".{out.name}.importing"
    if tmp.exists():
        shutil.rmtree(tmp)
    # one compiled scene per object for the replays (episodes are in id order, so an object's are
    # rarely neighbours: keep a few)
    replay_env = make_replay_env(scene_cache=4) if validate_physics else None
    try:
        rows = []
        for oid, o in objects.items():  # ids checked by read_recording; the resolve is a second guard
            mesh_file = resolve_inside(tmp, f"objects/{oid}/mesh.obj", path=src / "objects", field="object_id")
            mesh_file.parent.mkdir(parents=True, exist_ok=True)
            mesh_file.write_bytes(obj_bytes(o["mesh"]))
        for ep in tqdm(episodes, desc="importing", unit="ep", disable=not progress):
            replay = oracle_replay(ep, objects[ep.attrs["object_id"]]["mesh"], env=replay_env) if validate_physics else None
            ep.extra["oracle_replay"] = replay
            rel = f"episodes/{ep.id}.npz"
            sha = save_episode(ep, resolve_inside(tmp, rel, path=src / "episodes", field=None))
            meta = json.loads((src / "episodes" / ep.id / "meta.json").read_text())
            rows.append({
                "episode_id": ep.id, "object_id": ep.attrs["object_id"], "split": meta["split"],
                "category": ep.attrs["category"], "demonstrator": ep.attrs["demonstrator"],
                "demonstrator_id": ep.attrs["demonstrator_id"], "viewpoint": ep.attrs["viewpoint"],
                "grasp_type": ep.attrs["grasp_type"], "pair_similarity": f"{ep.attrs['pair_similarity']:.6f}",
                "rotation_deg": f"{ep.extra['rotation_deg']:.3f}",
                "flagged": "1" if replay is not None and not replay["valid"] else "0", "file": rel, "sha256": sha,
            })
        write_manifest(tmp / "manifest.csv", rows)
        counts = {s: sum(1 for r in rows if r["split"] == s) for s in SPLITS}
        atomic_write_json(tmp / "dataset.json", {
            "name": name or src.name, "suite": "imported", "format_version": FORMAT_VERSION,
            "imported_from": str(src.resolve()), "physics_validated": validate_physics,
            "counts": {"episodes": len(rows), "objects": len(objects), **counts,
                       "flagged": sum(1 for r in rows if r["flagged"] == "1")},
            "content_hash": dataset_hash(tmp),
        })
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        if replay_env is not None:
            replay_env.close()
    return out


def write_recording(ep: Episode, mesh_path: str | Path, root: str | Path, split: str, *, with_indices: bool = True,
                    with_object_poses: bool = True, with_tracks: bool = True) -> Path:
    """Write an episode in the recording layout above (the inverse of :func:`read_recording`): an
    executable description of the layout, and how the tests build a recording from generated data.
    The ``with_*`` switches leave out what a recorder may not have, so the importer derives it."""
    root = Path(root)
    for field, value in (("object_id", ep.attrs["object_id"]), ("episode_id", ep.id)):  # they name folders
        check_id(value, what=field.replace("_", " "), path=root, field=field)
    odir = root / "objects" / ep.attrs["object_id"]
    odir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(mesh_path, odir / f"mesh{Path(mesh_path).suffix}")
    (odir / "object.json").write_text(json.dumps({"category": ep.attrs["category"], "family": ep.extra.get("family", "")}))
    d = root / "episodes" / ep.id
    d.mkdir(parents=True, exist_ok=True)
    meta = {k: ep.attrs[k] for k in ("object_id", "demonstrator", "demonstrator_id", "viewpoint", "hand_side")}
    meta["split"] = split
    if with_indices:  # and the other optional annotations
        meta.update({k: ep.attrs[k] for k in ("hand_grasp_index", "hand_release_index", "grasp_index", "release_index",
                                              "grasp_type", "hand_scale")})
    (d / "meta.json").write_text(json.dumps(meta, indent=1))
    a = ep.arrays
    np.savez(d / "hand.npz", timestamps=a["hand_timestamps"], vertices=a["hand_points"].astype(np.float32),
             keypoints=a["hand_keypoints"], valid=a["hand_valid"])
    # the true poses, not a revision-4 Demo's tracked ones: object.npz is what the recorder measured, which
    # the importer (and the simulator after it) takes as where the object was, and its optional ``poses``
    # are truth/object_poses, so a tracked start beside them would not even agree with their first frame
    obj = {"pose_start": ep.start_pose, "pose_end": ep.target_pose}
    if with_object_poses:
        obj["poses"] = ep.truth["object_poses"]
    np.savez(d / "object.npz", **obj)
    np.savez(d / "umi.npz", timestamps=a["gripper_timestamps"], poses=a["gripper_poses"], width=a["gripper_width"])
    (d / "camera.json").write_text(json.dumps({"K": a["camera_K"].tolist(), "T_world_cam": a["camera_T_world_cam"].tolist(),
                                               "image_size": a["camera_image_size"].tolist()}))
    if with_tracks:
        np.savez(d / "tracks.npz", points_object=a["object_points"][a["object_track_ids"]],
                 tracks_2d=a["object_tracks_2d"], visibility=a["track_visibility"])
    return d
