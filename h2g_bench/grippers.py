"""Gripper geometry: the one place that defines G1, UMI and keypoint constants.

Sources: ``shared/reference/r1-lite-and-grippers.md`` §1.6 (Galaxea G1 URDF as shipped in
GalaxeaManipSim) and §2 (UMI: MuJoCo Menagerie model and the UMI SLAM pipeline).
All lengths in metres.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ParallelGripper:
    """What every method and the simulator need to know about a parallel-jaw gripper."""

    name: str
    max_width: float  # full opening between the inner pad faces
    finger_length: float  # from the finger root to the tip, along the approach axis
    finger_thickness: float  # along the closing axis
    finger_depth: float  # across the finger (TCP y)
    tcp_depth: float  # how far the TCP sits behind the fingertip along the approach axis
    palm_half_width: float  # half extent of the housing/plate across the closing axis


# Galaxea G1: 0–100 mm operating range; the GMS collision box per finger is 0.06 × 0.01 × 0.04.
# Fingers protrude ~78 mm beyond the front plate. The TCP sits 15 mm behind the visual tip, as for
# the UMI (whose SLAM TCP is the fingertip centre), so that a UMI TCP trajectory executed by the G1
# puts the object at the same place between the pads and the fingertips clear the table the same way.
G1 = ParallelGripper(
    name="g1",
    max_width=0.097,
    finger_length=0.078,
    finger_thickness=0.010,
    finger_depth=0.024,
    tcp_depth=0.015,
    palm_half_width=0.054,
)

# UMI hand-held gripper (Menagerie mesh): fingers 123 mm long, 25.8 mm thick, 83.4 mm max opening;
# the SLAM pipeline defines the TCP at the fingertip centre; eval uses max width 0.09.
UMI = ParallelGripper(
    name="umi",
    max_width=0.0834,
    finger_length=0.123,
    finger_thickness=0.0255,
    finger_depth=0.0258,
    tcp_depth=0.015,
    palm_half_width=0.05,
)

# Three-keypoint representation (DESIGN §3): k = [c, l, r], c = TCP − L·z at the finger roots,
# l/r = TCP ∓ (w0/2)·x at a fixed nominal opening. The values are gripper-agnostic on purpose:
# they only define a coordinate code for SE(3), so they must never change between checkpoints.
KEYPOINT_FINGER_LENGTH = 0.10
KEYPOINT_WIDTH = 0.08

# G1 in the simulator (gripper_link frame: x = approach, y = finger travel, z = across the finger).
G1_FINGER_JOINT_POS = (0.03689, 0.013453, 0.00012)  # finger 1 (+y); finger 2 mirrors y and z
G1_FINGER_RANGE = 0.05  # per finger: 0 = closed, 0.05 = open
G1_TCP_IN_GRIPPER_LINK = 0.078 - G1.tcp_depth  # along gripper_link x
G1_GRIP_FORCE = 120.0  # N per finger, below the 150 N rated grip force
