"""Recordings of executions and plans as MCAP files (Foxglove's well-known schemas).

:class:`~api.recording.execution.ExecutionRecorder` records an execution as it runs
(the command line's ``modur execute --record`` and the service's bridge);
:func:`~api.recording.plan_export.export_plan` writes a plan the same way
(``modur preview --mcap``); :func:`~api.recording.reader.read_recording` reads one
back for ``modur report``. Topics and schemas: :mod:`api.recording.writer`.
"""

from api.recording.execution import ExecutionRecorder
from api.recording.writer import McapRecording

__all__ = ["ExecutionRecorder", "McapRecording"]
