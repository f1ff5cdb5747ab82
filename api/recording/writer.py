"""One MCAP file written with the Foxglove SDK: the topics of a MODUR recording.

Topics (every one opens in Foxglove with no setup; angles in degrees):

=================================  ===========================  =========================
topic                              schema                       what
=================================  ===========================  =========================
``/tf``                            ``foxglove.FrameTransforms``  docks, modules, connectors
``/scene``                         ``foxglove.SceneUpdate``      bodies, SLG bands, discs
``/modules/{id}/measured``         ``modur.SlgAnglesDeg`` (JSON)  the six measured angles
``/modules/{id}/commanded``        ``modur.SlgAnglesDeg`` (JSON)  the setpoint tracked
``/modules/{id}/planned``          ``modur.SlgAnglesDeg`` (JSON)  the plan's angles
``/modules/{id}/relays``           ``modur.ModuleRelays`` (JSON)  motors on, connector phases
``/journal``                       ``foxglove.Log``              journal entries, notes
``/journal/entries``               ``modur.JournalEntry`` (JSON)  the same entries, as data
``/faults``                        ``foxglove.Log``              latched faults, errors
=================================  ===========================  =========================

A plot panel takes ``/modules/M_P/measured.AB`` directly. The file is written under
``NAME.part`` and renamed when it is closed, so a file with the ``.mcap`` name is
always complete.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import foxglove
import numpy as np
from foxglove.channels import FrameTransformsChannel, LogChannel, SceneUpdateChannel
from foxglove.messages import Log, LogLevel

from api.recording.scene import Geometry, LockState, scene_update, timestamp, transforms
from kinematics.constants import SLG_NAMES
from topology.parts import Port

__all__ = [
    "ANGLE_KINDS",
    "ANGLE_SCHEMA",
    "ENTRIES_TOPIC",
    "FAULTS_TOPIC",
    "JOURNAL_TOPIC",
    "METADATA_NAME",
    "RELAYS_SCHEMA",
    "SCENE_TOPIC",
    "TF_TOPIC",
    "ChannelSet",
    "McapRecording",
    "angle_topic",
    "relays_topic",
]

TF_TOPIC = "/tf"
SCENE_TOPIC = "/scene"
JOURNAL_TOPIC = "/journal"
ENTRIES_TOPIC = "/journal/entries"
FAULTS_TOPIC = "/faults"
METADATA_NAME = "modur"
ANGLE_KINDS = ("measured", "commanded", "planned")
_NUMBER_OR_NULL = {"type": ["number", "null"]}
ANGLE_SCHEMA: dict[str, Any] = {
    "title": "modur.SlgAnglesDeg",
    "description": "The six SLG angles of one module (deg, physical order AB..CD); "
    "null: not measured",
    "type": "object",
    "properties": {
        "step": {"type": "integer", "description": "plan step (-1: before the first)"},
        **{name: _NUMBER_OR_NULL for name in SLG_NAMES},
    },
    "required": ["step", *SLG_NAMES],
}
ENTRY_SCHEMA: dict[str, Any] = {
    "title": "modur.JournalEntry",
    "description": "One entry of the execution's journal (docs/protocol.md), as the "
    "service's GET /executions/{id} shows it",
    "type": "object",
    "properties": {
        "index": {"type": "integer"},
        "t_s": {"type": "number"},
        "event": {"type": "string"},
        "step": {"type": ["integer", "null"]},
    },
    "required": ["index", "t_s", "event"],
}
RELAYS_SCHEMA: dict[str, Any] = {
    "title": "modur.ModuleRelays",
    "description": "One module's motor relays (1: on) and connector hook phases",
    "type": "object",
    "properties": {
        "motors_on": {"type": "integer", "description": "bit i: motor i on (0-5 SLGs, 6-9 A-D)"},
        **{f"SLG_{n}": {"type": "integer"} for n in SLG_NAMES},
        **{f"hook_{c}": {"type": "integer"} for c in "ABCD"},
        **{f"phase_{c}": {"type": "string"} for c in "ABCD"},
        "queued": {"type": "integer", "description": "setpoint segments queued"},
        "faults": {"type": "integer", "description": "latched fault bits"},
    },
}


def angle_topic(module_id: str, kind: str) -> str:
    return f"/modules/{module_id}/{kind}"


def relays_topic(module_id: str) -> str:
    return f"/modules/{module_id}/relays"


def _degrees(slg_rad: np.ndarray) -> dict[str, float | None]:
    return {
        name: None if not np.isfinite(x) else round(float(np.degrees(x)), 4)
        for name, x in zip(SLG_NAMES, slg_rad, strict=True)
    }


class ChannelSet:
    """The recording's channels on one Foxglove context, made when first used."""

    def __init__(self, context: foxglove.Context) -> None:
        self.context = context
        self._typed: dict[str, Any] = {}
        self._json: dict[str, foxglove.Channel] = {}

    def typed(self, topic: str) -> Any:
        """The Foxglove-schema channel of ``topic`` (``/tf``, ``/scene`` or a log)."""
        channel = self._typed.get(topic)
        if channel is None:
            kind = {TF_TOPIC: FrameTransformsChannel, SCENE_TOPIC: SceneUpdateChannel}
            channel = kind.get(topic, LogChannel)(topic, context=self.context)
            self._typed[topic] = channel
        return channel

    def json(self, topic: str, schema: dict[str, Any]) -> foxglove.Channel:
        channel = self._json.get(topic)
        if channel is None:
            channel = foxglove.Channel(topic, schema=schema, context=self.context)
            self._json[topic] = channel
        return channel

    def close(self) -> None:
        for channel in [*self._json.values(), *self._typed.values()]:
            channel.close()


class McapRecording:
    """An MCAP file being written; :meth:`close` finishes it under its name.

    Every ``t_ns`` is the message's log time (and the time stamp inside it), in
    nanoseconds since the Unix epoch. With ``live`` (the channels of a live view,
    :mod:`api.recording.live`) every message also goes there.

    Raises:
        OSError: the file cannot be created.
    """

    def __init__(
        self, path: Path | str, *, metadata: Mapping[str, str], live: ChannelSet | None = None
    ) -> None:
        self.path = Path(path)
        self._part = self.path.with_name(self.path.name + ".part")
        context = foxglove.Context()
        try:
            self._writer = foxglove.open_mcap(
                str(self._part), allow_overwrite=True, context=context
            )
        except Exception as exc:  # the SDK raises its own error types for I/O
            raise OSError(f"cannot create {self._part}: {exc}") from exc
        self._writer.write_metadata(METADATA_NAME, dict(metadata))
        self._own = ChannelSet(context)
        self._sets = [self._own] if live is None else [self._own, live]
        self.counts: dict[str, int] = {}

    def _json(self, t_ns: int, topic: str, schema: dict[str, Any], message: Any) -> None:
        for channels in self._sets:
            channels.json(topic, schema).log(message, log_time=t_ns)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _typed(self, t_ns: int, topic: str, message: Any) -> None:
        for channels in self._sets:
            channels.typed(topic).log(message, log_time=t_ns)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    # ------------------------------------------------------------ messages
    def angles(self, t_ns: int, module_id: str, kind: str, step: int, slg_rad: np.ndarray) -> None:
        """Six angles of ``module_id`` on its ``measured``/``commanded``/``planned`` topic."""
        message = {"step": step, **_degrees(slg_rad)}
        self._json(t_ns, angle_topic(module_id, kind), ANGLE_SCHEMA, message)

    def relays(
        self,
        t_ns: int,
        module_id: str,
        *,
        motors_on: int,
        phases: tuple[str, ...],
        queued: int,
        faults: int,
    ) -> None:
        message: dict[str, Any] = {"motors_on": motors_on}
        message.update({f"SLG_{n}": motors_on >> i & 1 for i, n in enumerate(SLG_NAMES)})
        message.update({f"hook_{c}": motors_on >> (6 + i) & 1 for i, c in enumerate("ABCD")})
        message.update({f"phase_{c}": p for c, p in zip("ABCD", phases, strict=False)})
        message.update(queued=queued, faults=faults)
        self._json(t_ns, relays_topic(module_id), RELAYS_SCHEMA, message)

    def pose(self, t_ns: int, world: Geometry, locks: Mapping[Port, LockState]) -> None:
        """Frames and scene of one assembly pose."""
        self._typed(t_ns, TF_TOPIC, transforms(t_ns, world))
        self._typed(t_ns, SCENE_TOPIC, scene_update(t_ns, world, locks))

    def log(
        self,
        t_ns: int,
        name: str,
        text: str,
        *,
        level: LogLevel = LogLevel.Info,
        faults: bool = False,
    ) -> None:
        """A line on ``/journal`` (or ``/faults``)."""
        message = Log(timestamp=timestamp(t_ns), level=level, message=text, name=name)
        self._typed(t_ns, FAULTS_TOPIC if faults else JOURNAL_TOPIC, message)

    def entry(self, t_ns: int, entry: Mapping[str, Any]) -> None:
        """A journal entry, whatever its kind: a Log named after its event, with the
        entry as JSON; an entry that carries an error also goes to ``/faults``."""
        event = str(entry.get("event", "entry"))
        error = entry.get("error")
        level = LogLevel.Error if error else LogLevel.Info
        text = json.dumps(dict(entry), separators=(",", ":"), default=str)
        self.log(t_ns, event, text, level=level)
        self._json(t_ns, ENTRIES_TOPIC, ENTRY_SCHEMA, json.loads(text))
        if error:
            self.log(t_ns, event, str(error), level=LogLevel.Error, faults=True)

    # --------------------------------------------------------------- files
    def close(self) -> Path:
        """Finish the file and give it its name (a live view's channels stay)."""
        self._own.close()
        self._writer.close()
        os.replace(self._part, self.path)
        return self.path

    def discard(self) -> None:
        """Close and delete an unfinished file."""
        try:
            self._writer.close()
        finally:
            self._part.unlink(missing_ok=True)
