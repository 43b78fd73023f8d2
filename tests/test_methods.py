"""Method-level checks that need no training."""

import numpy as np
from h2g_bench.methods.retarget import MANO_TO_OPENPOSE, retarget_frame

from h2g_bench.data.hand import HandModel, open_pose
from h2g_bench.geometry import is_rotation
from h2g_bench.registry import make_method


def test_retarget_frame_closes_along_thumb_to_index_and_sits_between_them():
    J = HandModel(0.19).joints(open_pose("pinch"))[MANO_TO_OPENPOSE]
    T, width = retarget_frame(J)
    assert is_rotation(T[:3, :3])
    thumb, index = J[4], J[8]
    axis = (index - thumb) / np.linalg.norm(index - thumb)
    assert abs(np.dot(T[:3, 0], axis)) > 0.9  # closing axis ≈ thumb → index
    assert np.linalg.norm(T[:3, 3] - 0.5 * (thumb + index)) < 0.03
    assert width == np.linalg.norm(thumb - index)


def test_retarget_plans_are_finite_proper_and_inside_the_demo(smoke):
    m = make_method("retarget")
    for eid in smoke.episode_ids("test"):
        demo = smoke.demo(eid)
        plan = m.plan(demo, rng=np.random.default_rng(0)).validate()
        assert np.all(np.isfinite(plan.poses)) and is_rotation(plan.poses[:, :3, :3])
        assert demo.hand_timestamps[0] <= plan.timestamps[0] < plan.timestamps[-1] <= demo.hand_timestamps[-1]
