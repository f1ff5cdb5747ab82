"""Signed margins of the module constraints, for the planner's inverse kinematics.

The kernel lives in :mod:`kinematics.constraint_margins` (the replay simulator reports
the same margins, so each constraint has one formula); this module keeps the planner's
names.
"""

from __future__ import annotations

from kinematics.constraint_margins import (
    N_MARGINS,
    _margins,
    pose_margins,
    pose_margins_reference,
)

__all__ = ["N_MARGINS", "_margins", "pose_margins", "pose_margins_reference"]
