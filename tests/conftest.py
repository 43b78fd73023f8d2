"""Shared fixtures. The ``smoke`` suite (a few objects) is generated once per test session into
``.cache/test-cache`` (or ``$H2G_BENCH_TEST_CACHE``), so repeated local runs reuse it."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import h2g_bench  # noqa: F401  (first: it selects the headless GL backend before mujoco is imported)

ROOT = Path(__file__).resolve().parent.parent
TEST_CACHE = Path(os.environ.get("H2G_BENCH_TEST_CACHE", ROOT / ".cache" / "test-cache"))
os.environ.setdefault("H2G_BENCH_CACHE", str(TEST_CACHE))


@pytest.fixture(scope="session")
def smoke_generated() -> Path:
    """The smoke suite exactly as this machine generates it (its bytes depend on the numeric platform):
    its evaluation units too, not copied from the committed pack as a default build does."""
    import json

    from h2g_bench.synth.suites import build_dataset, suite_root

    root = suite_root("smoke")
    meta = root / "dataset.json"
    if not meta.exists() or "eval_from_pack" in json.loads(meta.read_text()):
        build_dataset(root, "smoke", workers=1, progress=False, eval_from_pack=False)
    return root


@pytest.fixture(scope="session")
def smoke_root(smoke_generated) -> Path:
    """smoke as the benchmark serves it on every machine: the training splits generated here, the
    evaluation splits the committed pack's bytes, so thresholds measured on them hold on every platform."""
    from h2g_bench.synth.eval_packs import with_committed_eval_splits
    from h2g_bench.synth.suites import pack_name

    return with_committed_eval_splits(smoke_generated, pack_name("smoke"), TEST_CACHE / "smoke-served")


@pytest.fixture(scope="session")
def smoke(smoke_root):
    from h2g_bench.data.io import Dataset

    return Dataset(smoke_root)


def make_episode(episode_id: str = "ep-000", n_h: int = 12, m_h: int = 30, m_o: int = 40, n_g: int = 10, k: int = 8):
    """A small, schema-valid episode built by hand (for io tests that need no generator)."""
    import numpy as np

    from h2g_bench.data.schema import Episode
    from h2g_bench.geometry import make_pose

    rng = np.random.default_rng(0)
    arrays = {
        "object_points": rng.normal(size=(m_o, 3)) * 0.02,
        "object_normals": rng.normal(size=(m_o, 3)),
        "object_pose_start": make_pose(None, [0.45, 0.1, 0.72]),
        "object_pose_end": make_pose(None, [0.45, -0.1, 0.72]),
        "hand_timestamps": np.arange(n_h) / 10.0,
        "hand_points": rng.normal(size=(n_h, m_h, 3)).astype(np.float16),
        "hand_keypoints": rng.normal(size=(n_h, 21, 3)).astype(np.float32),
        "hand_valid": np.ones(n_h, dtype=bool),
        "camera_K": np.eye(3),
        "camera_T_world_cam": np.eye(4),
        "camera_image_size": np.array([640, 480], dtype=np.int32),
        "object_track_ids": np.arange(k, dtype=np.int32),
        "object_tracks_2d": rng.normal(size=(n_h, k, 2)),
        "track_visibility": np.ones((n_h, k), dtype=bool),
        "contact_map_start": np.zeros(m_o),
        "contact_map_end": np.zeros(m_o),
        "gripper_timestamps": np.arange(n_g) / 10.0,
        "gripper_poses": np.repeat(np.eye(4)[None], n_g, 0),
        "gripper_width": np.full(n_g, 0.05),
    }
    truth = {
        "hand_keypoints": rng.normal(size=(n_h, 21, 3)),
        "wrist_poses": np.repeat(np.eye(4)[None], n_h, 0),
        "hand_contact_centre": rng.normal(size=(n_h, 3)),
        "object_poses": np.repeat(np.eye(4)[None], n_h, 0),
    }
    attrs = {
        "episode_id": episode_id, "object_id": "obj-0", "category": "toys", "hand_side": "right",
        "demonstrator": "adult_male", "demonstrator_id": "D01", "hand_scale": 1.0, "viewpoint": "exo_topdown",
        "hand_grasp_index": 2, "hand_release_index": 9, "grasp_index": 1, "release_index": 8,
        "grasp_type": "pinch", "pair_similarity": 0.95,
    }
    return Episode(arrays=arrays, truth=truth, attrs=attrs)
