"""Reading a MODUR recording back (the ``mcap`` reader; no Foxglove needed).

:func:`read_recording` returns the JSON topics as arrays: per module and kind
(``measured``, ``commanded``, ``planned``) the times and the six angles, and the
journal entries. The Foxglove-schema topics (frames, scene, logs) are counted, not
decoded.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from mcap.exceptions import McapError
from mcap.reader import make_reader

from api.recording.writer import ANGLE_KINDS, ENTRIES_TOPIC, METADATA_NAME
from kinematics.constants import SLG_NAMES
from topology.errors import InputError

__all__ = ["AngleSeries", "Recording", "read_recording"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class AngleSeries:
    """One module's angles of one kind: K samples."""

    t_s: FloatArray
    """(K,) seconds since the execution (or plan) began."""
    deg: FloatArray
    """(K, 6) degrees, AB..CD; NaN where not measured."""
    step: npt.NDArray[np.int64]
    """(K,) the plan step of each sample (-1: before the first)."""


@dataclass
class Recording:
    """What a recording holds."""

    metadata: dict[str, str]
    topics: dict[str, tuple[str, int]]
    """topic -> (schema name, message count)."""
    t0_ns: int
    """Log time of t = 0 (the ``started`` entry of an execution; 0 for a plan)."""
    angles: dict[str, dict[str, AngleSeries]] = field(default_factory=dict)
    """module id -> kind -> series."""
    journal: list[dict[str, Any]] = field(default_factory=list)

    @property
    def kind(self) -> str:
        return self.metadata.get("kind", "execution")


def read_recording(path: Path | str) -> Recording:
    """Read ``path`` (an MCAP file written by :mod:`api.recording`).

    Raises:
        InputError: the file cannot be read or is not an MCAP recording.
    """
    path = Path(path)
    raw: dict[tuple[str, str], list[tuple[int, dict[str, Any]]]] = {}
    entries: list[tuple[int, dict[str, Any]]] = []
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                raise InputError(f"{path}: an MCAP file without a summary (not finished?)")
            counts = summary.statistics.channel_message_counts
            topics = {
                c.topic: (
                    summary.schemas[c.schema_id].name if c.schema_id else "",
                    counts.get(i, 0),
                )
                for i, c in summary.channels.items()
            }
            metadata: dict[str, str] = {}
            for record in reader.iter_metadata():
                if record.name == METADATA_NAME:
                    metadata = dict(record.metadata)
            wanted = [t for t in topics if t == ENTRIES_TOPIC or _angle_topic(t) is not None]
            for _, channel, message in reader.iter_messages(topics=wanted, log_time_order=True):
                data = json.loads(message.data)
                if channel.topic == ENTRIES_TOPIC:
                    entries.append((message.log_time, data))
                    continue
                key = _angle_topic(channel.topic)
                assert key is not None
                raw.setdefault(key, []).append((message.log_time, data))
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc}") from exc
    except (McapError, ValueError, KeyError) as exc:
        raise InputError(f"{path}: not a MODUR recording ({exc})") from exc
    if not metadata:
        raise InputError(f"{path}: not a MODUR recording (no '{METADATA_NAME}' metadata)")
    t0 = 0
    if metadata.get("kind") != "plan" and entries:
        t0 = entries[0][0] - round(float(entries[0][1].get("t_s", 0.0)) * 1e9)
    out = Recording(metadata, topics, t0, journal=[e for _, e in entries])
    for (mid, kind), samples in raw.items():
        out.angles.setdefault(mid, {})[kind] = AngleSeries(
            np.array([(t - t0) / 1e9 for t, _ in samples]),
            np.array(
                [
                    [np.nan if d.get(n) is None else float(d[n]) for n in SLG_NAMES]
                    for _, d in samples
                ]
            ).reshape(-1, 6),
            np.array([int(d.get("step", -1)) for _, d in samples], dtype=np.int64),
        )
    return out


def _angle_topic(topic: str) -> tuple[str, str] | None:
    parts = topic.split("/")
    if len(parts) == 4 and parts[0] == "" and parts[1] == "modules" and parts[3] in ANGLE_KINDS:
        return parts[2], parts[3]
    return None
