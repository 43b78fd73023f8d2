"""The episode data model (DESIGN §4) and its validation.

An :class:`Episode` is one paired demonstration: what the human did (as an estimator observed it),
what the paired UMI gripper did (the learning target), and the noise-free ``truth`` used only for
scoring and diagnostics. A :class:`Demo` is what a transfer method may see: the episode without the
gripper fields and without ``truth``, plus the object mesh.

Field shapes are declared once in :data:`FIELDS`; validation checks every declared field for
presence, dtype kind, shape (with named dimensions that must agree across fields) and finiteness,
and raises :class:`DatasetError` naming the file and the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

FORMAT_VERSION = 1

# the paper's five object categories, and "custom" for a user's objects that belong to none of them
CATEGORIES = ("food", "decor", "beauty", "necessities", "toys", "custom")
DEMONSTRATOR_GROUPS = ("adult_male", "adult_female", "child")
VIEWPOINTS = ("first_person", "ego_topdown", "third_person", "exo_topdown")
HAND_SIDES = ("right", "left")
NUM_HAND_JOINTS = 21

# MANO joint order (21 joints, with fingertips appended as in OpenPose/MediaPipe-style exports).
MANO_JOINT_NAMES = (
    "wrist",
    "index1", "index2", "index3",
    "middle1", "middle2", "middle3",
    "pinky1", "pinky2", "pinky3",
    "ring1", "ring2", "ring3",
    "thumb1", "thumb2", "thumb3",
    "thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip",
)


class DatasetError(ValueError):
    """A dataset file is missing, malformed or inconsistent. The message names file and field."""

    def __init__(self, path: Any, field: str | None, message: str):
        self.path = str(path)
        self.field = field
        self.message = message
        where = f"{self.path}" + (f" [field '{field}']" if field else "")
        super().__init__(f"{where}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        """Rebuild from the constructor's arguments: the default pickles ``self.args`` (the one
        formatted message) and calls ``DatasetError(message)``, which fails in the process that
        unpickles it — a worker's error would kill the pool's result thread and hang the run.
        ``__dict__`` goes along as the state, so notes and attributes added later survive too."""
        return type(self), (self.path, self.field, self.message), self.__dict__


@dataclass(frozen=True)
class FieldSpec:
    shape: tuple[Any, ...]  # ints are fixed sizes, strings are named dimensions
    kind: str  # numpy dtype kind(s) accepted: "f" float, "i" int, "b" bool, "U" str
    finite: bool = True
    method_visible: bool = True  # False → withheld from the Demo
    required: bool = True  # False → only some revisions store it


# Array fields of an episode (strings and scalars are attributes of Episode, see below).
FIELDS: dict[str, FieldSpec] = {
    "object_points": FieldSpec(("M_o", 3), "f"),
    "object_normals": FieldSpec(("M_o", 3), "f"),
    "object_pose_start": FieldSpec((4, 4), "f"),
    "object_pose_end": FieldSpec((4, 4), "f"),
    "hand_timestamps": FieldSpec(("N_h",), "f"),
    "hand_points": FieldSpec(("N_h", "M_h", 3), "f"),
    "hand_keypoints": FieldSpec(("N_h", 21, 3), "f"),
    # the joint each hand point moves with (revision 4 on): the estimator's noise moves skin with its
    # bone, so the file stores hand_points as int8 offsets from these keypoints (data.hand_codec)
    "hand_point_joint": FieldSpec(("M_h",), "i", required=False),
    "hand_valid": FieldSpec(("N_h",), "b"),
    "camera_K": FieldSpec((3, 3), "f"),
    "camera_T_world_cam": FieldSpec((4, 4), "f"),
    "camera_image_size": FieldSpec((2,), "i"),
    "object_track_ids": FieldSpec(("K",), "i"),
    "object_tracks_2d": FieldSpec(("N_h", "K", 2), "f"),
    "track_visibility": FieldSpec(("N_h", "K"), "b"),
    # RGB-D capture (generator revision 4 on): the depth camera's reading (m, along the optical axis) at
    # each track's reported pixel; NaN where it reads no object (hand or table in front, no return)
    "object_tracks_depth": FieldSpec(("N_h", "K"), "f", finite=False, required=False),
    "contact_map_start": FieldSpec(("M_o",), "f"),
    "contact_map_end": FieldSpec(("M_o",), "f"),
    # the paired UMI demonstration: the learning target, never shown to a method at test time
    "gripper_timestamps": FieldSpec(("N_g",), "f", method_visible=False),
    "gripper_poses": FieldSpec(("N_g", 4, 4), "f", method_visible=False),
    "gripper_width": FieldSpec(("N_g",), "f", method_visible=False),
}

# Noise-free quantities (``truth/<name>`` in the file). Never given to a method. The noise-free
# hand surface is not stored (it is ~0.5 MB an episode); the skeleton, wrist poses and contact
# centre are, which is what scoring and diagnostics use.
TRUTH_FIELDS: dict[str, FieldSpec] = {
    "hand_keypoints": FieldSpec(("N_h", 21, 3), "f", method_visible=False),
    "wrist_poses": FieldSpec(("N_h", 4, 4), "f", method_visible=False),
    "hand_contact_centre": FieldSpec(("N_h", 3), "f", method_visible=False),
    "object_poses": FieldSpec(("N_h", 4, 4), "f", method_visible=False),
    # the object's true start and target poses, stored where the Demo's object_pose_start / _end are a
    # pose tracker's reports (generator revision 4 on); absent, the Demo's are exact (revisions ≤ 3)
    "object_pose_start": FieldSpec((4, 4), "f", method_visible=False, required=False),
    "object_pose_end": FieldSpec((4, 4), "f", method_visible=False, required=False),
}

# Scalar attributes: (python type, withheld from Demo?)
SCALARS: dict[str, tuple[type, bool]] = {
    "episode_id": (str, False),
    "object_id": (str, False),
    "category": (str, False),
    "hand_side": (str, False),
    "demonstrator": (str, False),  # group ∈ DEMONSTRATOR_GROUPS
    "demonstrator_id": (str, False),
    "hand_scale": (float, False),  # hand length / 0.19 m
    "viewpoint": (str, False),
    "hand_grasp_index": (int, False),
    "hand_release_index": (int, False),
    "grasp_index": (int, True),
    "release_index": (int, True),
    "grasp_type": (str, False),
    "pair_similarity": (float, True),
}


class _Fields:
    """Attribute access to stored fields (``ep.hand_points``, ``ep.object_id``) plus shared views."""

    arrays: dict[str, np.ndarray]
    attrs: dict[str, Any]
    _missing = "{}"

    def __getattr__(self, name: str) -> Any:
        d = self.__dict__
        if "arrays" in d and name in d["arrays"]:
            return d["arrays"][name]
        if "attrs" in d and name in d["attrs"]:
            return d["attrs"][name]
        raise AttributeError(self._missing.format(name))

    @property
    def id(self) -> str:
        return str(self.attrs["episode_id"])

    @property
    def camera(self) -> dict[str, np.ndarray]:
        return {
            "K": self.arrays["camera_K"],
            "T_world_cam": self.arrays["camera_T_world_cam"],
            "image_size": self.arrays["camera_image_size"],
        }


@dataclass
class Episode(_Fields):
    """One paired demonstration, exactly as stored. Arrays in ``arrays``, noise-free in ``truth``."""

    arrays: dict[str, np.ndarray]
    truth: dict[str, np.ndarray]
    attrs: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)  # free-form diagnostics (JSON-serialisable)

    @property
    def grasp_pose(self) -> np.ndarray:
        """Ground-truth UMI TCP pose at the grasp frame (the GOA reference)."""
        return self.arrays["gripper_poses"][int(self.attrs["grasp_index"])]

    @property
    def start_pose(self) -> np.ndarray:
        """Where the object truly starts (the simulator places it here)."""
        return self.truth.get("object_pose_start", self.arrays["object_pose_start"])

    @property
    def target_pose(self) -> np.ndarray:
        """Where the object truly belongs: the pose SR and TOPA score against. ``truth/object_pose_end``
        where the Demo's pose is a tracker's report; in revisions ≤ 3 the Demo's pose itself."""
        return self.truth.get("object_pose_end", self.arrays["object_pose_end"])

    def manipulation_contact_centre(self) -> np.ndarray:
        """Noise-free hand contact-centre trajectory from grasp to release (the TS reference)."""
        a, b = int(self.attrs["hand_grasp_index"]), int(self.attrs["hand_release_index"])
        return self.truth["hand_contact_centre"][a : b + 1]

    def to_demo(self, mesh: Any = None) -> Demo:
        """The method-visible part as read-only copies: editing a Demo can never edit the scored episode."""
        arrays = {k: _read_only_copy(v) for k, v in self.arrays.items() if FIELDS[k].method_visible}
        attrs = {k: v for k, v in self.attrs.items() if not SCALARS[k][1]}
        return Demo(arrays=arrays, attrs=attrs, mesh=None if mesh is None else mesh.copy())


def _read_only_copy(a: np.ndarray) -> np.ndarray:
    out = np.array(a, copy=True)
    out.flags.writeable = False
    return out


@dataclass
class Demo(_Fields):
    """What a transfer method sees: observations of the human demonstration and the object mesh.

    It deliberately has no gripper fields and no ``truth``; asking for them raises AttributeError,
    so a method cannot peek at the answer by accident.
    """

    arrays: dict[str, np.ndarray]
    attrs: dict[str, Any]
    mesh: Any = None  # trimesh.Trimesh in the object frame

    _missing = "Demo has no field '{}' (gripper and truth fields are withheld)"


def _check_array(path: Any, name: str, spec: FieldSpec, value: Any, dims: dict[str, int]) -> None:
    if not isinstance(value, np.ndarray):
        raise DatasetError(path, name, f"expected an array, got {type(value).__name__}")
    if value.dtype.kind not in spec.kind and not (spec.kind == "f" and value.dtype.kind in "i"):
        raise DatasetError(path, name, f"expected dtype kind '{spec.kind}', got {value.dtype}")
    if value.ndim != len(spec.shape):
        raise DatasetError(path, name, f"expected shape {spec.shape}, got {value.shape}")
    for size, want in zip(value.shape, spec.shape):
        if isinstance(want, int):
            if size != want:
                raise DatasetError(path, name, f"expected shape {spec.shape}, got {value.shape}")
        else:
            if dims.setdefault(want, size) != size:
                raise DatasetError(
                    path, name, f"dimension {want}={size} disagrees with {dims[want]} in other fields"
                )
    if spec.finite and value.dtype.kind == "f" and not np.all(np.isfinite(value)):
        bad = int(np.sum(~np.isfinite(value)))
        raise DatasetError(path, name, f"{bad} non-finite value(s) (NaN or inf)")


def validate_episode(ep: Episode, path: Any = "<memory>") -> dict[str, int]:
    """Check every field; return the named dimensions (N_h, M_o, ...)."""
    dims: dict[str, int] = {}
    for name, (typ, _) in SCALARS.items():
        if name not in ep.attrs:
            raise DatasetError(path, name, "missing")
        if not isinstance(ep.attrs[name], typ) or (typ is int and isinstance(ep.attrs[name], bool)):
            raise DatasetError(path, name, f"expected {typ.__name__}, got {type(ep.attrs[name]).__name__}")
    if ep.attrs["category"] not in CATEGORIES:
        raise DatasetError(path, "category", f"'{ep.attrs['category']}' not in {CATEGORIES}")
    if ep.attrs["demonstrator"] not in DEMONSTRATOR_GROUPS:
        raise DatasetError(path, "demonstrator", f"'{ep.attrs['demonstrator']}' not in {DEMONSTRATOR_GROUPS}")
    if ep.attrs["viewpoint"] not in VIEWPOINTS:
        raise DatasetError(path, "viewpoint", f"'{ep.attrs['viewpoint']}' not in {VIEWPOINTS}")
    if ep.attrs["hand_side"] not in HAND_SIDES:
        raise DatasetError(path, "hand_side", f"'{ep.attrs['hand_side']}' not in {HAND_SIDES}")
    for name, spec in FIELDS.items():
        if name not in ep.arrays:
            if not spec.required:
                continue
            raise DatasetError(path, name, "missing")
        _check_array(path, name, spec, ep.arrays[name], dims)
    for name, spec in TRUTH_FIELDS.items():
        if name not in ep.truth:
            if not spec.required:
                continue
            raise DatasetError(path, f"truth/{name}", "missing")
        _check_array(path, f"truth/{name}", spec, ep.truth[name], dims)
    poses = [(name, ep.arrays[name]) for name in ("object_pose_start", "object_pose_end")]
    poses += [(f"truth/{name}", ep.truth[name]) for name in ("object_pose_start", "object_pose_end") if name in ep.truth]
    for name, T in poses:
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-5) or abs(np.linalg.det(R) - 1) > 1e-5:
            raise DatasetError(path, name, "rotation block is not a proper rotation")
    for name, n in (("grasp_index", dims["N_g"]), ("release_index", dims["N_g"]),
                    ("hand_grasp_index", dims["N_h"]), ("hand_release_index", dims["N_h"])):
        if not 0 <= ep.attrs[name] < n:
            raise DatasetError(path, name, f"index {ep.attrs[name]} outside [0, {n})")
    if ep.attrs["grasp_index"] >= ep.attrs["release_index"]:
        raise DatasetError(path, "release_index", "must come after grasp_index")
    if ep.attrs["hand_grasp_index"] >= ep.attrs["hand_release_index"]:
        raise DatasetError(path, "hand_release_index", "must come after hand_grasp_index")
    if np.any(ep.arrays["object_track_ids"] < 0) or np.any(ep.arrays["object_track_ids"] >= dims["M_o"]):
        raise DatasetError(path, "object_track_ids", "index outside object_points")
    joint = ep.arrays.get("hand_point_joint")
    if joint is not None and (np.any(joint < 0) or np.any(joint >= NUM_HAND_JOINTS)):
        raise DatasetError(path, "hand_point_joint", f"index outside the {NUM_HAND_JOINTS} hand keypoints")
    return dims

