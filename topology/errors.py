"""The one exception tree of the MODUR project.

Every error a user can cause derives from :class:`ModurError` and names what was wrong
and where (module id, connector, constraint, JSON path). Foreign exceptions are
translated once, at the edge that meets them, with ``raise X from exc``.

::

    ModurError
    ├── InputError                  bad user input (CLI exit 2, HTTP 4xx)
    │   ├── PoseInputError          a pose array of the wrong shape, NaN, out of range
    │   └── ConfigurationFormatError  a configuration or plan file that does not parse
    ├── ConfigurationError          a configuration that parses but is not valid
    │   ├── StructureError          unknown ids, connector used twice, no dock path, ...
    │   └── GeometryError           a broken module constraint, open loop, collision
    ├── KinematicsError             a numerical failure inside the kinematics
    │   └── InverseKinematicsError  no joint state reaches the requested target
    ├── PlanningError               the planner could not deliver a plan
    │   ├── InvalidProblem          start or goal invalid, module counts differ
    │   ├── NoPlanFound             the search space within the limits holds no plan
    │   │   └── TargetUnreachable   no valid joint state puts a connector at a target
    │   ├── PlanningTimeout         the time limit ran out
    │   ├── PlanningCancelled       cancelled by the caller
    │   └── PathPlanningError       OMPL found no collision-free path for a motion
    ├── ReplayError                 a plan document the simulator cannot replay at all
    └── BridgeError                 the hardware bridge
        ├── ProtocolError           a malformed frame, CRC failure, bad payload
        │   └── VersionMismatch     the device speaks another protocol version
        ├── LinkError               the port vanished, could not be opened, timed out
        ├── DeviceFault             the device reported a fault (dead-man, reboot, sensor)
        │   ├── DeviceRebooted      a HELLO in mid-session: the device reset
        │   ├── SensorFault         a sensor channel reports a failure
        │   └── MotorStalled        an SLG driven but not moving (motor or sensor stuck)
        └── ExecutionError          a plan step could not be executed on the robot
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from topology.problems import Problem

__all__ = [
    "BridgeError",
    "ConfigurationError",
    "ConfigurationFormatError",
    "DeviceFault",
    "DeviceRebooted",
    "ExecutionError",
    "GeometryError",
    "InputError",
    "InvalidProblem",
    "InverseKinematicsError",
    "KinematicsError",
    "LinkError",
    "ModurError",
    "MotorStalled",
    "NoPlanFound",
    "PathPlanningError",
    "PlanningCancelled",
    "PlanningError",
    "PlanningTimeout",
    "PoseInputError",
    "ProtocolError",
    "ReplayError",
    "SensorFault",
    "StructureError",
    "TargetUnreachable",
    "VersionMismatch",
]


class ModurError(Exception):
    """Base of every MODUR error. ``code`` is a stable machine-readable identifier."""

    code = "modur_error"


class InputError(ModurError, ValueError):
    code = "bad_input"


class PoseInputError(InputError):
    code = "bad_pose"


class _Findings:
    """Every problem of an error: ``problems`` as lines (``"$.connections[3].b: ..."``),
    ``records`` as structured ones (:class:`~topology.problems.Problem`: location, code,
    message), which edges render without reading the lines back. Records given among
    ``problems`` are also lines; ``records`` given apart leave the lines as written."""

    args: tuple[Any, ...]

    def _keep(
        self, problems: Sequence[str | Problem] | None, records: Sequence[Problem] | None
    ) -> None:
        given = list(problems or [])
        self.problems: list[str] = [str(p) for p in given]
        self.records: list[Problem] = [p for p in given if isinstance(p, Problem)]
        self.records += records or []

    def __reduce__(self) -> tuple[Any, ...]:  # the problems survive a process boundary
        return (type(self), (*self.args[:1], self.problems, self.records))


class ConfigurationFormatError(_Findings, InputError):
    """A file or data that is not a configuration (or plan) document; where the place
    is known, ``records`` locates each problem (``code`` ``bad_configuration_format``)."""

    code = "bad_configuration_format"

    def __init__(
        self,
        message: str,
        problems: Sequence[str | Problem] | None = None,
        records: Sequence[Problem] | None = None,
    ) -> None:
        super().__init__(message)
        self._keep(problems, records)


class ConfigurationError(_Findings, ModurError):
    """A configuration that parses but is not valid; ``problems`` lists every problem."""

    code = "invalid_configuration"

    def __init__(
        self,
        message: str,
        problems: Sequence[str | Problem] | None = None,
        records: Sequence[Problem] | None = None,
    ) -> None:
        super().__init__(message)
        self._keep(problems, records)


class StructureError(ConfigurationError):
    code = "invalid_structure"


class GeometryError(ConfigurationError):
    code = "invalid_geometry"


class KinematicsError(ModurError):
    code = "kinematics_error"


class InverseKinematicsError(KinematicsError):
    code = "ik_failed"


class PlanningError(ModurError):
    code = "planning_error"


class InvalidProblem(_Findings, PlanningError):
    """Start or goal invalid, or the two cannot be compared; ``problems`` says why
    (``records``: those located in the request, e.g. under ``start`` or ``goal``)."""

    code = "invalid_problem"

    def __init__(
        self,
        message: str,
        problems: Sequence[str | Problem] | None = None,
        records: Sequence[Problem] | None = None,
    ) -> None:
        super().__init__(message)
        self._keep(problems, records)


class NoPlanFound(PlanningError):
    code = "no_plan"


class TargetUnreachable(NoPlanFound):
    """A connector cannot reach target ``index`` of a motion: the nearest state found
    is ``position_mm`` and ``angle_rad`` away; ``binding`` names the limit that held it."""

    code = "target_unreachable"

    def __init__(
        self, message: str, *, index: int, position_mm: float, angle_rad: float, binding: str
    ) -> None:
        super().__init__(message)
        self.index, self.binding = index, binding
        self.position_mm, self.angle_rad = position_mm, angle_rad
        self.problems: list[str] = [
            f"targets[{index}]: best reach {position_mm:.1f} mm and "
            f"{math.degrees(angle_rad):.1f} deg away; bound by {binding}"
        ]


class PlanningTimeout(PlanningError):
    code = "planning_timeout"


class PlanningCancelled(PlanningError):
    code = "planning_cancelled"


class PathPlanningError(PlanningError):
    code = "path_planning_failed"


class ReplayError(ModurError):
    code = "replay_error"


class BridgeError(ModurError):
    code = "bridge_error"


class ProtocolError(BridgeError):
    code = "protocol_error"


class VersionMismatch(ProtocolError):
    code = "protocol_version_mismatch"


class LinkError(BridgeError):
    code = "link_error"


class DeviceFault(BridgeError):
    code = "device_fault"


class DeviceRebooted(DeviceFault):
    code = "device_rebooted"


class SensorFault(DeviceFault):
    code = "sensor_fault"


class MotorStalled(DeviceFault):
    code = "motor_stalled"


class ExecutionError(BridgeError):
    code = "execution_error"
