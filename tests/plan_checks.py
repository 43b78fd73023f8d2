"""What a learned method's plan must share with the demonstration it came from — what
``GripperPlan.validate()`` cannot know (it sees the plan alone: finite, proper rotations, shapes).
Imported by the method tests, which set the tolerances they measured."""

from __future__ import annotations

import numpy as np

from h2g_bench.plan import GripperPlan


def assert_spans_the_demonstration(plan: GripperPlan, episode) -> None:
    """The plan's time stamps are the hand's over its annotated grasp → release window: a plan that
    covered another stretch of the demonstration (or an invented duration) fails."""
    g0, g1 = episode.attrs["hand_grasp_index"], episode.attrs["hand_release_index"]
    np.testing.assert_array_equal(plan.timestamps, episode.arrays["hand_timestamps"][g0 : g1 + 1])


def contact_offsets(plan: GripperPlan, episode) -> tuple[float, float]:
    """Distances (m) of the planned grasp and the last planned pose to the true hand contact centre
    at the demonstrated grasp and release frames (``truth/``, which the method never sees)."""
    return pose_contact_offsets(plan.grasp_pose, plan.poses[-1], episode)


def pose_contact_offsets(grasp: np.ndarray, release: np.ndarray, episode) -> tuple[float, float]:
    """:func:`contact_offsets` for two 4x4 TCP poses (e.g. a plan's before the IK step moved them)."""
    g0, g1 = episode.attrs["hand_grasp_index"], episode.attrs["hand_release_index"]
    centre = episode.truth["hand_contact_centre"]
    return (float(np.linalg.norm(grasp[:3, 3] - centre[g0])),
            float(np.linalg.norm(release[:3, 3] - centre[g1])))
